# Legend of the labelled benchmark maps (../shared/data/ipa/labeled/).
# training_Fr101.png holds one stray pixel each of 79 and 82 inside rooms (anti-aliasing);
# they are room.
room: [77, 79, 82]
corridor: [115]
doorway: [179]
wall: [0]
