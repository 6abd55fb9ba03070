# @package _global_
# Beyond the paper (issue #27): one R-SAC policy for real fields it has never seen. Every episode of every
# robot is on a newly generated field (env.random_layout.generator=fields: polygons, orchard and farmyard
# fields in turn; 16 fields stepped at once, one per training robot), in metres: a 0.5 m robot, 1 m steps,
# a 20 m lidar. Demonstrations and DAgger labels come from each field's exact planner (SlotExpert).
# Scored on the shipped fields (conf/fields/) and on held-out generated fields by benchmarks/generalist_fields.py
# (1,000 random pairs per row, static and moving, alone / shielded / with the planner takeover).
# Issue #28 (docs/results/policy-alone.md): the labels step along the expert's path, its paths keep what room a
# tree row has, the networks get the unit vector to the target and the observation the map rays (second round);
# 32 lidar rays and 64 map rays over 60 m on a 0.25 m raster (third round) and five DAgger rounds (fifth round:
# the policy alone better than the second round on every row, paired by 5 seeds; pre-training about twice as long).
# Run: rsac-train +experiment=generalist_fields
experiment: generalist_fields   # tag: rsac-report groups runs by (experiment, arm)
arm: ${algo.name}
env:
  layout: random
  layout_seeds: [0, 1000000]      # training fields; held out: seeds >= 1,000,000
  start: random
  target: random
  robot_radius: 0.5
  step_length: 1.0
  goal_radius: 1.0
  lidar_range: 20.0
  max_steps: 600
  obstacle_speed: 0.3             # env=dynamic (scoring); training fields are static
  min_target_distance: 10.0
  lidar_rays: 32                  # 11.25 degrees apart: a 1 m robot in a 1.8 m tree alley
  map_observation:
    kind: rays                    # clear ranges to the field's static map
    rays: 64
    reach: 60.0                   # m: a 3 m farmyard gate seen from across the yard
    cell_size: 0.25               # m: the clearance raster the rays trace
    trace_steps: 32               # sphere-tracing steps: rays through gates and along walls
  random_layout:
    generator: fields
    num_obstacles: 320            # orchards have up to ~300 trees
    field_slots: 16
    slot_lifetime: 200            # the expert's 16 fields of 32 robots are replaced every 200 steps
expert:
  clearance: 1.0
  noise: 0.3
  frames: 150000
  num_envs: 512
  dagger_rounds: 5                # the BC actor drives, the expert labels its states, BC again: five times
  dagger_steps: 5000
  label: along_path               # a full step along the path past corners (not one shrinking to each vertex)
  fallback_clearances: [0.5, 0.25, 0.1]  # paths through tree rows keep what room there is
model:
  target_bearing: true            # the target's direction at any distance (its vector over the field is ~0 near it)
algo:
  pretrain_steps: 8000
  pretrain_batch_size: 512
  pretrain_cosine: true
  pretrain_lr: 1.0e-3
  buffer_size: 200000
  bc_online: true
collector:
  total_frames: 20000
eval:
  env:
    layout: conf/fields/f2c_test_parcel.geojson   # the Fields2Cover parcel; the full table: the benchmark
  targets: [random]
  random_episodes: 200
