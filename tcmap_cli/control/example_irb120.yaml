# irb120.yaml: two ABB IRB120 robots running open_abb's RAPID server (RAPID/SERVER.mod),
# for `tcmap control --robots irb120.yaml` and `tcmap stub robots --robots irb120.yaml`.
#
# Units: millimetres, degrees, seconds; quaternions in ABB order [w, x, y, z].
# Poses are TCP poses in the robot's work-object frame. Both robots here use the SAME physical
# work object (the table, calibrated on each controller), so their tool points are directly
# comparable; if they are not, give each robot's wobj_in_world.
#
# Every target outside workspace_mm, any step over the hard limit, a speed over the cap, or tool
# points closer than safety.min_tool_distance_mm is refused before anything is sent.

safety:
  min_tool_distance_mm: 60       # closest the two tool points may come (checked along each MoveL)
  max_tcp_speed_mm_s: 100        # cap for every robot's speed.tcp_mm_s (tcmap ceiling: 250)
  max_ori_speed_deg_s: 45        # cap for speed.ori_deg_s (tcmap ceiling: 90)
  pose_tolerance_mm: 0.5         # a pose read back after a move must agree within these
  pose_tolerance_deg: 0.5

robots:
  - name: left
    host: 127.0.0.1              # the controller's address (192.168.125.1 on a real IRB120)
    port: 5000                   # SERVER.mod's serverPort; 0 = any free port (stubs only)
    robot_type: "120"            # model the controller reports (code 98 "IRB 120-3/0.6"), exact
    tool: {position_mm: [0, 0, 120], quaternion_wxyz: [1, 0, 0, 0]}        # TCP on the flange
    work_object: {position_mm: [0, 400, 0], quaternion_wxyz: [1, 0, 0, 0]} # table in the base
    # wobj_in_world: {position_mm: [0, 0, 0], quaternion_wxyz: [1, 0, 0, 0]}  # default identity
    home: {position_mm: [0, -120, 150], quaternion_wxyz: [0, 1, 0, 0]}     # start (stubs)
    speed: {tcp_mm_s: 50, ori_deg_s: 20}
    zone: fine                   # or {pzone_tcp_mm: 1, pzone_ori_mm: 1, zone_ori_deg: 0.1}
    workspace_mm: {min: [-150, -250, 60], max: [150, -40, 300]}            # work-object frame
    # workspace_mm on_exceed: reject (default: stop) or clamp (the target goes to the box's
    # nearest point; e.g. min z at the height where the held object meets the table)
    step_limits:
      translation_mm: 5          # soft limit per action ...
      rotation_deg: 2
      on_exceed: clamp           # ... clamp (scale the action down) or reject (stop)
      hard_translation_mm: 15    # never exceeded, whatever on_exceed says
      hard_rotation_deg: 6
    timeouts_s: {connect: 3, reply: 2, motion: 30, settle: 0.1}

  - name: right
    host: 127.0.0.1
    port: 5001
    robot_type: "120"
    tool: {position_mm: [0, 0, 120], quaternion_wxyz: [1, 0, 0, 0]}
    work_object: {position_mm: [0, 400, 0], quaternion_wxyz: [0, 0, 0, 1]} # base turned 180°
    home: {position_mm: [0, 120, 150], quaternion_wxyz: [0, 1, 0, 0]}
    speed: {tcp_mm_s: 50, ori_deg_s: 20}
    zone: fine
    workspace_mm: {min: [-150, 40, 60], max: [150, 250, 300]}
    step_limits: {translation_mm: 5, rotation_deg: 2, on_exceed: clamp,
                  hard_translation_mm: 15, hard_rotation_deg: 6}
    timeouts_s: {connect: 3, reply: 2, motion: 30}

control:                         # paper section IV-A
  alpha: 0.3                     # gain of u = -alpha L^+ e
  gamma: 1.0e-9                  # Tikhonov term of L = dX U^T (U U^T + gamma I)^-1 (+gamma)
  buffer_size: 6                 # B >= 6 past actions per gripper
  explore_translation_mm: 2.0    # size of the B exploratory actions per gripper
  explore_rotation_deg: 0.5
  dither: 0.0                    # add a random action of this fraction of the exploration size
                                 # to every control action (persistent excitation; not in the
                                 # paper; 0.5 with a camera + mapper, see sample_data/irb120.yaml)
  alpha_min: 0.0                 # > 0: the gain sinks towards alpha_min while ||e|| rises, climbs
                                 # back to alpha while it falls (not in the paper; 0 = fixed)
  dither_follows_gain: false     # scale the dither with that gain
  damping: 0.0                   # > 0: damped least squares in u = -alpha L^+ e (not in the
                                 # paper): an action direction whose response is weaker than
                                 # this x the strongest (sizes in exploration steps) is damped,
                                 # so e's noise along it is not amplified (0.1 in the sample)
  forgetting: 1.0                # < 1: buffer column i (0 the newest) weighs forgetting^i in L
                                 # (least squares with forgetting; not in the paper; 1 = equal)
  adaptive_step: 0.0             # > 0: a control action moves at most this x ||e|| / ||e||
                                 # at the first control action, in exploration steps (a step
                                 # limit that shrinks near the target; not in the paper; 0 = off)
  jacobian_update: buffer         # L per gripper: buffer = eq. 24 on the buffer at every action;
                                 # broyden = eq. 24 after the exploration, then a rank-one
                                 # (Broyden) correction by each action; secant = eq. 24, then
                                 # that correction by the newest column (not in the paper)
  broyden_gain: 1.0              # the correction's gain, in (0, 1]
  broyden_refill: 0              # broyden: eq. 24 again every this many actions (0 = never)
  broyden_min_step: 0.0          # broyden: actions under this many exploration steps leave L
                                 # unchanged (their change is mostly perception noise)
  prior: none                    # L per gripper shrunk towards zero (none, eq. 24 with +gamma)
                                 # or towards the rigid motion of the points about the grasp,
                                 # scaled per point: points = scale fitted to the buffer,
                                 # kernel = exp(-(d / (prior_kernel x object size))^2),
                                 # fit_kernel = the kernel length that fits the buffer best;
                                 # needs a source that knows the grasps (--sim; else none is
                                 # used, with a warning; not in the paper)
  prior_weight: 1.0              # the prior's weight, in exploration steps per action axis
  prior_kernel: 0.5              # kernel: its length, a fraction of the object's RMS radius
  match_correction: 0.0          # > 0: move each matched target point towards the target
                                 # surface point closest to its tracked point, by at most this
                                 # x sqrt(target area) (not in the paper; README: measured)
  max_iterations: 60             # control iterations after the exploration
  stop_error_m: 0.0              # stop when ||e|| (m) falls below this ...
  stop_ratio: 0.05               # ... or below this fraction of the first ||e||
  plateau_iterations: 0          # stop (plateau, exit 0) when the best ||e|| of this many
  plateau_improvement: 0.02      # iterations is not this fraction below the best before; 0 = off
  divergence_ratio: 0.2          # stop (diverged, exit 1) when ||e|| stays above (1 + this) x
  divergence_iterations: 5       # the best ||e|| reached for this many iterations in a row
  return_to: none                # after the stop, in steps within the per-step limits (not in
                                 # the paper): none = stay; best = back to the poses of the
                                 # lowest ||e|| held (3 in a row) after plateau, max_iterations
                                 # or diverged; mean = after plateau, to each robot's mean pose
                                 # over the plateau's window (after diverged: best)
  increment_frame: wobj          # actions in work-object axes (wobj) or tool axes (tool)
  seed: 0                        # exploratory actions

# Optional: what `tcmap control --robots irb120.yaml` runs without further options.
camera: sim                      # sim | realsense | {replay: recording.mcap}
scenario: linear                 # simulation scenario (`linear`: built-in synthetic object)
# target: target.ply             # target shape (mesh); relative to this file
# perception:                    # object segmentation (command line: --color, --tolerance, ...)
#   color: "#eb5014"             # object colour '#RRGGBB' or 'L,a,b'; default: chosen on frame 0
#   tolerance: 30                # largest CIELAB distance ΔE from the object colour
#   depth_range: [0.2, 1.5]      # metres; pixels outside are not the object
