# irb120.yaml for the sample: two ABB IRB120 robots (open_abb RAPID server) closing the loop on
# the simulated sheet-bend object (`camera: sim`), towards sheet-bend/target.ply.
# Schema: tcmap_cli/control/config.py (`tcmap control --print-example-config` prints the
# documented example). Units: mm, degrees, seconds; quaternions [w, x, y, z].
# For the stub robots both controllers run on this machine (127.0.0.1, ports 5000/5001).

safety:
  min_tool_distance_mm: 60       # closest the two tool points may come
  max_tcp_speed_mm_s: 100        # cap for every robot's speed.tcp_mm_s
  max_ori_speed_deg_s: 45
  pose_tolerance_mm: 0.5
  pose_tolerance_deg: 0.5

robots:
  - name: left                   # holds the sheet's left edge (gripper "left" of sheet-bend)
    host: 127.0.0.1
    port: 5000
    robot_type: "120"
    tool: {position_mm: [0, 0, 120], quaternion_wxyz: [1, 0, 0, 0]}
    work_object: {position_mm: [0, 400, 0], quaternion_wxyz: [1, 0, 0, 0]}
    home: {position_mm: [0, -150, 100], quaternion_wxyz: [0, 1, 0, 0]}
    speed: {tcp_mm_s: 50, ori_deg_s: 20}
    zone: fine
    # the floor is the table: at home (z = 100) the held edge rests on it, so a target below
    # z = 100 would press the object into the table; clamp stops it there (docs/control.md)
    workspace_mm: {min: [-150, -250, 100], max: [150, -40, 300], on_exceed: clamp}
    step_limits: {translation_mm: 5, rotation_deg: 2, on_exceed: clamp,
                  hard_translation_mm: 15, hard_rotation_deg: 6}
    timeouts_s: {connect: 3, reply: 2, motion: 30, settle: 0.1}

  - name: right                  # holds the right edge
    host: 127.0.0.1
    port: 5001
    robot_type: "120"
    tool: {position_mm: [0, 0, 120], quaternion_wxyz: [1, 0, 0, 0]}
    work_object: {position_mm: [0, 400, 0], quaternion_wxyz: [0, 0, 0, 1]}
    home: {position_mm: [0, 150, 100], quaternion_wxyz: [0, 1, 0, 0]}
    speed: {tcp_mm_s: 50, ori_deg_s: 20}
    zone: fine
    workspace_mm: {min: [-150, 40, 100], max: [150, 250, 300], on_exceed: clamp}
    step_limits: {translation_mm: 5, rotation_deg: 2, on_exceed: clamp,
                  hard_translation_mm: 15, hard_rotation_deg: 6}
    timeouts_s: {connect: 3, reply: 2, motion: 30, settle: 0.1}

control:                         # paper section IV-A; tuned on the simulated loop (README)
  alpha: 0.5
  gamma: 1.0e-9
  buffer_size: 10                # > 6: the least squares of eq. 24 average the perception noise
  explore_translation_mm: 3.0    # the points jitter ~1 mm between frames at rest: explore above it
  explore_rotation_deg: 1.0
  dither: 0.5                    # persistent excitation (keeps the buffer's rank; not in the paper)
  damping: 0.1                   # damped least squares: weak responses not amplified (README)
  prior: points                  # L shrunk towards each gripper's rigid motion, scaled per point
  prior_weight: 3.0              # (fitted to the buffer), not towards zero (README; needs --sim)
  match_correction: 0.0          # off: in closed loop it did not pay on every mapper (README)
  max_iterations: 250            # README, ### tcmap control: the measured table
  stop_error_m: 0.0
  stop_ratio: 0.05
  plateau_iterations: 60         # stop (exit 0) when 60 iterations bring < 2 % on the best ||e||
  plateau_improvement: 0.02
  divergence_ratio: 0.2          # diverged: ||e|| > 1.2 x its best ...
  divergence_iterations: 8       # ... 8 iterations in a row
  return_to: mean                # after plateau: each robot to its mean pose over those 60
                                 # iterations, nearer the floor's centre (README); diverged: best
  increment_frame: wobj
  seed: 0

camera: sim                      # the ARAP simulator stands in for the RealSense
scenario: sheet-bend             # built-in simulation scenario (tcmap simulate sheet-bend)
target: sheet-bend/target.ply    # target shape, relative to this file
