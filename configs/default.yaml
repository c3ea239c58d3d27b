# topomap default settings. Every number has its unit in the key or the comment.
# A file passed with --config may hold any subset of these keys; --set SECTION.KEY=VALUE
# overrides one. The values in topomap/config.py are the same (a test checks it). The package
# ships this file as topomap/data/default.yaml (a link here) and reads its defaults from it.

map:
  max_cells: 50000000        # largest map accepted (width × height cells)
  unknown_blocks_beams: true # unknown cells stop simulated beams, like walls
  robot_radius_m: 0.2        # places (graph nodes) are the free space a robot disc of this
                             # radius reaches: specks and ray leaks into unknown space are not
                             # (topomap/hygiene.py; 0 with min_place_area_m2 0: every free cell)
  min_place_area_m2: 1.0     # a reachable component whose disc footprint is smaller is no place
  clutter_max_diameter_m: 0.7  # an occupied or unknown object standing alone (touching no other
                             # blocking cell and no map edge) that fits in a disc of this diameter
                             # about its centre (a chair, a stool, a bin, a pillar) does not stop
                             # simulated beams: walls are joined to the building, and the training
                             # buildings are unfurnished (0: off; it stays in the map otherwise)
  align: "off"               # pose normalisation (topomap/align.py): auto estimates the walls'
                             # dominant direction modulo 90° and, when it is clear and more than
                             # align_min_deg off the axes, builds the map resampled into the
                             # walls' frame and carries the answer back to the map; off (the
                             # default: auto did not gain in benchmarks/invariance.py, see the
                             # README) builds it as given; a number is the walls' direction in
                             # degrees (counter-clockwise), resampled whatever the estimate
  align_min_deg: 2.0         # auto resamples only walls more than this off the axes (°): below it
                             # a wall's cell steps are 29+ cells apart, and resampling would cost
                             # 2/3 of a cell of every door's width

scan:
  n_beams: 360               # beams per 360° scan, beam k at 2πk/n counter-clockwise from +x
  max_range_m: 30.0          # beam length cap (m)
  block_size: 16384          # scans simulated at once; bounds memory
  exact: false               # true: cast and classify every free cell; false: classify a coarse
                             # lattice and refine it where the class changes (topomap/lattice.py)
  lattice_spacing_m: 0.2     # the coarse lattice holds every 2^L-th row and column, the largest
                             # 2^L cells within this (0.05 m cells: L = 2; 0 or below a cell: exact)
  lattice_margin: 0.1        # a cell takes its lattice neighbours' mean histogram only where they
                             # agree on the class, each by at least this margin (z is in 0..1)

sensor:                      # the laser a model serves (DESIGN §9); its step is 360° / scan.n_beams
  fov_deg: 360.0             # field of view (°); below 360: a front laser centred on the heading,
                             # with a beam at each end (180° at 1° = 181 beams)
  beam_order: ccw            # ccw | cw: order of the beams in a recorded scan

features:
  clip_thresholds_m: [1.0, 2.0, 4.0, 8.0]  # beams clipped at θ before mean/std of Δ (m)
  gap_thresholds_m: [0.25, 0.5, 1.0, 2.0]  # a gap is Δ_i > θ (m)
  relative_gap_taus: [0.5, 0.75]           # a relative gap is ρ_i < τ (unitless)

boosting:
  n_rounds: 200              # T, weak classifiers per binary classifier
  order: exhaustive          # exhaustive (try every class order) | heuristic (paper's)
  validation_fraction: 0.2   # share of samples held out to choose the order
  weak: [threshold, interval]
  order_rate: cells          # rate that picks the order: samples (plain validation rate) |
                             # cells (validation samples reweighted to the maps' class frequencies)
  prior_correction: false    # add ½ ln(p(c_k) / p(later classes)) to each score F_k (p from the maps)

training:
  n_samples: 100000          # training samples in all, stratified over the classes
  sampling: proportional     # equal (n/K per class) | proportional (to the maps' cell counts)
  min_class_share: 0.05      # proportional: each class gets at least this share of the samples
  seed: 0
  noise_std_m: 0.0           # Gaussian range noise on training scans (m)
  dropout_prob: 0.0          # share of training beams with no return (read as track.no_return says)
  short_return_prob: 0.0     # share of training beams stopped early by people or clutter
  short_return_mean_m: 1.0   # mean distance of those (m; exponential, cut at the true range)
  hmm_observations: 50       # h: observations per class averaged into z̄(l)
  hmm_runs: 1000             # simulated moves per map for the Move transition matrix
  hmm_step_min_m: 0.2        # length of a simulated move (m)
  hmm_step_max_m: 0.5
  # Move transitions by distance: simulated straight runs per map in each band of lengths
  hmm_distance_edges_m: [0.05, 0.15, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0]   # band edges (m)
  hmm_distance_runs: 500
  # evidence weight beta(d) of P(z | l) = exp(-beta KL): one random walk per map with steps in
  # each band (edges, m); per band, among the candidates with which no map's rate drops by more
  # than hmm_max_loss_points (all but a share hmm_max_losing_share of the maps; if no candidate
  # manages, those with the fewest such maps), the one with the best mean change of the per-map
  # rate by the HMM, a loss counting hmm_loss_weight times a gain
  hmm_walk_step_edges_m: [0.05, 0.2, 0.5, 1.5]
  hmm_walk_poses: 300         # poses of each walk
  hmm_loss_weight: 3.0
  hmm_max_loss_points: 1.0    # (percentage points of the per-pose rate)
  hmm_max_losing_share: 0.0
  hmm_kl_weights: [0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0]

relaxation:
  iterations: 50             # at most this many updates
  tolerance: 0.0001          # stop when no probability changes by more than this
  freeze: 0.000001           # local convergence: a block of cells (a row of 16) whose own and
                             # neighbouring probabilities all changed less than this in the last
                             # update is not updated again until a neighbour changes (0: off)

regions:
  min_room_area_m2: 1.0      # smaller room/corridor regions take their main neighbour's label
  min_door_area_m2: 0.1      # smaller doorway regions do the same
  max_door_area_m2: 3.0      # larger doorway regions are clutter between furniture, not doors,
                             # and do the same (topomap's addition to the paper; 0: no bound)
  max_enclosed_area_m2: 5.0  # a region up to this size whose only neighbour besides doorways
                             # is one room or corridor region, open to it along more border
                             # than its doorways, joins it (addition; 0: off)
  open_border_m: 1.4         # such a region also joins when it is open to that one region along
                             # more border than this, wider than a door (doors.max_width_m):
                             # a nook between two doors of a room (0: off)
  join_enclosed_corridors: true  # a corridor region whose only neighbours besides doorways are
                             # one larger room, sharing more border with it than with its
                             # doorways, joins the room: a corridor is a passage between
                             # places, not a patch inside one room (addition)
  corridor_open_share: 0.25  # such a corridor region also joins that room when it is open to it along
                             # more than this share of its whole outline (walls, doorways and the room;
                             # the same at any angle), whatever its doorways: 1/4 is open along its
                             # longer side, the strip in front of a room's doors (0: off)
  join_corridor_bands: true  # a corridor region of at most max_enclosed_area_m2 that touches a doorway
                             # and whose other neighbours are two or more larger rooms, sharing more
                             # border with them than with its doorways, joins them: the band the
                             # scans between two doors of one room draw across it, which cuts the
                             # room in two (a doorless passage between rooms stays) (addition)

doors:                       # geometric doors between spaces the classifier joined (addition)
  enabled: true
  min_width_m: 0.6           # clear width of a door opening, between its two jambs
  max_width_m: 1.4
  max_depth_m: 0.5           # walking across the opening, each side opens within this
  open_margin_m: 0.5         # "opens": the free run along the door line grows by this much
  min_jamb_m: 0.5            # the wall goes on at least this far beyond each end (not chairs)
  band_m: 0.15               # door lines are thickened by this much on both sides
  min_side_area_m2: 4.0      # a door must separate two spaces at least this large
  n_directions: 0            # 0: any direction (each cell along the line to its nearest wall);
                             # 2 (0°, 90°) or 4 (also 45°, 135°)
  robot_sides: true          # those two spaces are where a disc of map.robot_radius_m can go
                             # (Euclidean clearance): a gap narrower than the robot beside an
                             # object does not join them (false: any 8-connected free cells)
  drop_one_sided: true       # then a doorway region (the classifier's or found here) all of whose
                             # sides are one of those spaces, joined without it, and of one class
                             # (a gap between a cabinet's end and a wall in one room, its floor
                             # joined round the cabinet) is no door: it takes its main neighbour's
                             # label (false: every doorway region stays)

region_classes:              # each region's class from its cells' votes and its shape (issue 19)
  enabled: true              # build: the model's region classifier decides every non-doorway
                             # region's class (models without one: no change)
  train: true                # train: learn it on the training maps' predicted regions
  n_rounds: 100              # T of each region classifier
  max_maps: 0                # train: at most this many training maps (drawn with training.seed;
                             # each is built whole, which takes seconds); 0: all of them
  cross_fit: true            # train: those maps' cell votes come from a decision list boosted
                             # without them (the other maps; two halves when all maps are used),
                             # as noisy as on a new building; false: the model's own votes
  weighting: cells           # train: each region weighs its cells; balanced: each class's regions
                             # together weigh the same
  keep_margin: 0.0           # train (recorded in the model): a region keeps its label unless another
                             # class's region score beats that label's by more than this
  n_bags: 0                  # train: each region classifier is the mean of this many boosts, each
                             # on a bootstrap resample of the training buildings (a building drawn
                             # twice weighs twice), so that no one building's regions decide; 0: one
  features: all              # train: all | region: without the four that describe the building
                             # (log_area_vs_median, area_rank, log_space_area, space_share)
  merge: false               # build: two touching regions that the step gives one class become one
                             # region; false: every region stays what segmentation found, with its new
                             # class (the step decides classes, not boundaries)
  merge_open_m: 1.4          # build, merge false: a region open to regions of its own class (not
                             # doorways) along more than merge_open_share of its outline is a strip of
                             # their floor, not a place: it joins each larger one it shares more than
                             # this border with, wider than a door (m; lengths the same at any angle;
                             # 0: off): the band across a room between its two doors, corridor to the
                             # scans and room to the region step
  merge_open_share: 0.667    # that share of the region's whole outline (walls included; 0-1)

hmm:
  stay_below_m: 0.05         # a step shorter than this is the action Stay
  lag_m: 1.0                 # a pose's label also uses the observations up to this far further
                             # along the path (m; fixed-lag smoothing, about one doorway deep);
                             # 0: the paper's filter, observations up to the pose only
  cap_evidence_per_metre: true  # a metre of path counts at most the evidence of a metre at the
                             # model's longest learned spacing (β(d) <= β(D)·d/D): scans a few cm
                             # apart repeat their classification errors rather than add evidence

track:                       # recorded scans: CARMEN logs and ROS bags
  max_pose_gap_s: 0.5        # a scan takes the pose interpolated between the poses around it when both
                             # are at most this far in time, else the nearest within it; a scan farther
                             # from every pose is an error (s)
  map_frame: map             # ROS: poses are wanted in this frame; /tf is chained from it to the laser
  no_return: interpolate     # interpolate | max_range: a recorded beam without return (glass, black or
                             # grazing surfaces) reads as its valid neighbours interpolated along the scan
                             # (indoors a real "nothing within 80 m" is rare), or as the max range
