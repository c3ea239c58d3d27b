# Default legend of topomap: class name → grey values 0-255 and/or "#rrggbb" colours.
# Used to read labelled maps for training and to paint --labels / --raw-labels.
# The order of the classes is the model's class order. `wall` is no sample: it blocks beams.
room: ["#4e79a7"]
corridor: ["#f28e2b"]
doorway: ["#e15759"]
wall: ["#000000"]
