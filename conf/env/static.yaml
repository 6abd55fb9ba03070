# The paper's field (Section 4): 600 x 600, eight Table 2 obstacles, start (0, 0), static obstacles.
# The keys are FieldEnv's keyword arguments (schema: rsac_rl.configs.EnvConfig).
defaults:
  - /schema/env@_here_   # the typed schema (rsac_rl.configs.EnvConfig)
  - _self_
layout: paper            # paper | random | path/to/layout.yaml (width, height, obstacles: [[x, y, w, h], ...])
start: [0, 0]            # [x, y] or random
target: [500, 500]       # [x, y] or random
dynamic: false           # obstacles move every step
obstacle_speed: 2.0      # units an obstacle moves per step (dynamic mode)
max_steps: 1000          # episode truncation (Table 1)
step_length: 5.0         # the longest robot step
goal_radius: 5.0         # the target counts as reached within this distance
robot_radius: 0.0        # obstacles are inflated by this for a round robot
action: continuous       # continuous (SAC) | discrete (discrete SAC, DQN, D3QN)
num_headings: 8          # discrete headings at 2*pi*k/K
lidar_rays: 16           # range readings around the robot
lidar_range: 100.0       # readings are capped at (and normalised by) this range
compile: false           # compile the env's step (AOTInductor, cached on disk; worth it for thousands of robots; ~20-30 s once)
min_target_distance: 50.0  # random targets lie at least this far from the start
edge_target_prob: 0.0    # share of random targets placed on the field boundary (e.g. (600, 600))
layout_seeds: [0, 10000] # field seeds drawn by layout=random ([low, high))
random_layout:           # how layout=random draws a field
  num_obstacles: 8
  min_size: 30.0
  max_size: 120.0
  generator: rects       # rects (training: independent, may overlap) | touching | overlapping | compound (L/U) | real fields: polygons | orchard | farmyard | fields (the three in turn)
  field_slots: 16        # real fields: this many fields at once, the robots split evenly among them
  slot_lifetime: 0       # real fields: a field is replaced when all its robots finish an episode, or after this many steps (0: max_steps; its robots are then truncated)
robot:                   # the robot's kinematics (rsac_rl/envs/kinematics.py); speeds and turns per step
  kinematics: holonomic  # holonomic (the paper's point robot) | unicycle (differential drive) | ackermann (car-like)
  v_min: 0.0             # slowest forward speed (negative: reverse allowed); steering robots
  v_max: null            # fastest forward speed (null: step_length)
  w_max: 0.7853981633974483  # unicycle: largest turn rate (radians per step; pi/4)
  accel: 0.0             # largest speed change per step (0: no limit)
  w_accel: 0.0           # unicycle: largest turn-rate change per step (0: no limit)
  min_turn_radius: null  # ackermann: smallest turning radius (null: 4 step lengths)
  max_steer: 0.6         # ackermann: largest steering angle (radians)
  steer_rate: 0.0        # ackermann: largest steering change per step (0: no limit)
  arc_tolerance: null    # arcs are tested on chords within this; the robot is simulated this much larger (null: 1 % of step_length)
  start_heading: random  # random | target (facing it) | an angle in radians
noise:                   # sensor and actuation noise (rsac_rl/envs/noise.py); Gaussians truncated at 3 std; all off
  lidar_std: 0.0         # lidar range noise (field units, per reading)
  lidar_dropout: 0.0     # probability that a ray returns nothing (reads lidar_range)
  pose_std: 0.0          # observed position error per axis (field units; i.i.d. per step)
  heading_std: 0.0       # observed heading error (radians; steering robots)
  action_std: 0.0        # executed action error (action units, per component)
  latency_steps: 0       # the action executes this many steps late (continuous actions)
  randomize: false       # domain randomisation: each episode draws each level uniformly in [0, level]
map_observation:         # the field's static map in the observation (rsac_rl/envs/map_view.py)
  kind: none             # none | raster (cells x cells occupancies around the robot) | rays (clear ranges to the robot-grown map)
  cells: 16              # raster: the view is cells x cells points (cells^2 more observation values)
  cell_size: null        # the raster's cells (field units; null: raster 2 step lengths, rays half a step)
  samples: 3             # raster sub-points per cell side (a cell's occupancy: the fraction not free)
  rays: 32               # rays: how many directions (that many more observation values)
  reach: null            # rays: how far they look (field units; null: twice lidar_range)
  trace_steps: 12        # rays: sphere-tracing steps (a ray far along a wall or through a gate needs more)
reward:                  # Section 3.3 magnitudes (see rsac_rl/envs/field_env.py)
  progress: 1.0          # x (previous distance - distance) / step_length
  closer: 0.0            # added when the robot got closer than at the previous step
  farther: -0.1          # added otherwise
  step: 0.0              # added every step
  collision: -10.0       # replaces the reward on a collision (episode ends)
  out_of_field: -1.0     # added when a step tries to leave the field (robot held at the boundary)
  goal: 10.0             # added on reaching the target (episode ends)
