# Mock Baxter simulation core (smach_recovery.sim): every tunable.
# Loaded by SimConfig.from_yaml / the mock_baxter node (rosparam).  Units: m, s, kg, N, rad, Hz.
# Frames: base (x forward, y left, z up).  Poses [x y z qw qx qy qz].  See docs/mock_baxter.md.
seed: 0
engine: mujoco                    # physics engine: MuJoCo 4.1 (the only one; docs/mock_baxter.md)
physics_dt: 0.001                 # physics step (s); every stream rate must be <= 1/physics_dt
rates:                            # published stream rates (Hz)
  endpoint_state: 100.0           # /robot/limb/right/endpoint_state
  wrench: 1000.0                  # /robotiq_force_torque_wrench
  tactile_static: 1000.0          # /TactileSensor4/StaticData
  tactile_dynamic: 1000.0         # /TactileSensor4/Dynamic
  gripper_state: 100.0            # /robot/end_effector/right_gripper/state

interface:                        # batch runs only (sim.SimRobot): what the ROS link adds (the mock node ignores it)
  command_latency: [0.05, 1.5]    # s from a node's trajectory command to the arm receiving it: goal lookup,
                                  # DMP planning, action round trip; low + (high - low) * u^3, u ~ U(0, 1).
                                  # Over ROS the arm starts 0.1-0.5 s after the skill tag on an idle 2-core
                                  # machine and up to seconds on a loaded one (bench/ros_false_alarms.py)
  startup_delay: [1.0, 8.0]       # s the world runs before the task starts (ROS: the kitting node comes up
                                  # 3-8 s after the mock Baxter), uniform

arm:                              # Baxter right arm as a compliant Cartesian tracker
  home_pose: [0.62, -0.30, 0.12, 0.0, 1.0, 0.0, 0.0]   # above, front-right of the table, pointing down
  workspace_min: [0.20, -0.90, -0.26]                  # commanded waypoints must lie in this box
  workspace_max: [1.10, 0.60, 0.65]
  time_constant: 0.05             # set-point filter (critically damped), omega = 1/time_constant
  velocity_feedforward: 0.8       # 1 = no lag on constant-velocity segments
  max_linear_velocity: 1.0        # m/s   (set-point limits)
  max_linear_acceleration: 3.0    # m/s^2
  max_angular_velocity: 2.0       # rad/s
  max_angular_acceleration: 8.0   # rad/s^2
  compliance_time_constant: 0.05  # impedance around the set-point: stiffness = mass / tc^2
  rotational_compliance_time_constant: 0.11  # the same for rotation: stiffness = inertia / tc^2 (a soft wrist)
  wrist_pivot_offset: 0.2         # m behind the end effector (tool -z) the hand turns about; 0 = about
                                  # the end effector (see docs/mock_baxter.md, "HC rotation")
  effective_mass: 3.0             # kg -> 1200 N/m Cartesian stiffness
  effective_inertia: 0.2          # kg m^2 -> 16.5 N m/rad
  max_force: 60.0                 # N: most the arm pushes against an obstacle (joint torque limits)
  max_torque: 10.0                # N m
  vibration_accel_std: 0.1        # AR(1) acceleration disturbance (MuJoCo: as joint forces), calibrated on
  vibration_angular_accel_std: 0.15  # the real recordings' nominal spread (docs/mock_baxter.md)
  vibration_time_constant: 0.02
  settle_position_tolerance: 0.003     # trajectory done when within these of the last point
  settle_orientation_tolerance: 0.02
  settle_velocity_tolerance: 0.02
  squish_enabled: false           # Baxter's squish detection everywhere (else only around injected TC/WC:
                                  # the nominal node 1 drags the open fingers through packed objects, ~100 N)
  squish_force: 16.0              # N: Baxter's squish detection -- an environment contact force above this ...
  squish_time: 0.05               # s ... for this long pauses the trajectory (set-point held, still pressing) ...
  squish_pause: 2.0               # s ... then it goes on (0 disables).  Obstructed trajectories time out.
  control_period: 0.01            # s: the MuJoCo world's command period (Baxter's joint commands: 100 Hz); the
                                  # set-point filter, gripper, co-worker and anomaly logic run once per period

gripper:                          # Baxter electric parallel gripper with tactile pads
  max_width: 0.10
  speed: 0.10                     # m/s (fully closes in 1 s)
  grip_force: 30.0                # N squeeze once in contact
  pad_width: 0.020                # 4 taxel columns (tool x)
  pad_length: 0.035               # 7 taxel rows (tool z); tool origin = pad centre
  finger_thickness: 0.012
  tip_extension: 0.008            # fingertip beyond the pad
  palm_half_size: [0.035, 0.07]   # gripper body (tool x, y) half sizes
  palm_offset: 0.06               # palm plane distance behind the pads' top edge
  tool_mass: 0.9                  # gripper + fingers distal to the FT sensor
  tool_com: [0.0, 0.0, -0.08]     # tool frame
  sensor_offset: 0.14             # FT sensor origin at tool z = -sensor_offset

wrench_noise:                     # Robotiq FT (raw, not tared)
  bias_force_std: 3.0             # constant offset per sensor (N)
  bias_torque_std: 0.15
  drift_force: 0.1                # random walk, N/sqrt(s): real spread across executions 0.39-0.63 N
  drift_torque: 0.006
  force_std: 0.32                 # white noise: real step noise 0.135 N at 20 Hz
  torque_std: 0.011
  spike_rate: 0.3                 # single-sample spikes per second
  spike_force: 2.0
  spike_torque: 0.06

endpoint_noise:                   # Baxter endpoint_state
  force_std: 1.2                  # joint-torque wrench estimate noise
  torque_std: 0.15
  bias_force_std: 1.5
  bias_torque_std: 0.1
  filter_time_constant: 0.03
  proximal_gain: 0.7              # share of arm-link forces that appears in the estimate
  position_std: 5.0e-05
  gripper_width_std: 0.0001

tactile:                          # StaticData: 2 x 28 taxels, raw units
  baseline_mean: 1500.0
  offset_std: 13.0                # std over a pad at rest (real: ~16-18 with the noise)
  noise_std: 11.0                 # per-reading noise, calibrated on the real nominal step noise
  saturation: 4095.0
  pressure_gain: 82.0             # calibrated: std over a pad while holding ~170-240
  area_exponent: 0.5
  texture_std: 0.25               # per-grasp surface unevenness
  deflection_gradient: 0.6        # pressure grows towards the palm (finger bending)
  line_width: 0.0035              # bottle line-contact width (m)
  false_contact_rate: 0.4         # loose-electronics bursts per second (at rest)
  false_contact_accel_gain: 1.0   # rate x (1 + gain |a|)
  false_contact_duration: [0.004, 0.04]
  false_contact_amplitude: [120.0, 900.0]
  false_contact_taxels: [1, 4]
  dead_pad_probability: 0.18      # the left pad dead (every taxel 0) for a whole run: real left pad flat at 0
                                  # through 8 of 44 development recordings (docs/realdata.md)

dynamic:                          # Dynamic: capacitive mV per finger
  offset_mv: [12.0, -8.0]
  offset_std: 3.0
  noise_std: 1.5
  force_gain: 6.0                 # mV per N of pad-force change
  vibration_gain: 2.0             # mV per m/s^2 along the closing axis
  highpass_time_constant: 0.04

world:
  table_z: -0.20                  # table top
  table_min: [0.15, -1.00]        # the table top's edges (x, y): an object that rolls or slides past
  table_max: [1.25, 0.75]         # them drops to the floor (out of the world; the co-worker brings it back)
  bin_min: [0.50, -0.12]          # collection bin rectangle (x, y) in front of the robot
  bin_max: [0.85, 0.40]
  box:                            # packaging box, to the robot's right
    position: [0.60, -0.55]       # centre (x, y); its frame is the inner floor centre
    yaw: 0.0
    inner_size: [0.38, 0.30]
    wall_height: 0.11
    wall_thickness: 0.008
    wall_collision_thickness: 0.06  # walls collide as slabs this thick (outwards): no tunnelling
    floor_thickness: 0.004
    slots:                        # place targets in the box frame (3 x 2 grid, as in task.yaml)
      - [-0.125, -0.075, 0.0]
      - [0.000, -0.075, 0.0]
      - [0.125, -0.075, 0.0]
      - [-0.125, 0.075, 0.0]
      - [0.000, 0.075, 0.0]
      - [0.125, 0.075, 0.0]
  tag_size: 0.06                  # AprilTag 36h11 edge (m), one per object on its top face

objects:                          # frame = centroid, z up; size (x, y, z), bottle: x = y = diameter
  - {name: tea_box, tag_id: 1, shape: box, size: [0.075, 0.062, 0.070], mass: 0.031, friction: 0.6}
  - {name: cracker_box, tag_id: 2, shape: box, size: [0.080, 0.060, 0.190], mass: 0.210, friction: 0.6}
  - {name: juice_bottle, tag_id: 3, shape: bottle, size: [0.079, 0.079, 0.204], mass: 1.055, friction: 0.35}
  - {name: water_bottle, tag_id: 4, shape: bottle, size: [0.065, 0.065, 0.210], mass: 0.520, friction: 0.4}
  - {name: soap_box, tag_id: 5, shape: box, size: [0.095, 0.065, 0.055], mass: 0.135, friction: 0.5}
  - {name: spray_bottle, tag_id: 6, shape: bottle, size: [0.068, 0.068, 0.230], mass: 0.620, friction: 0.45}

coworker:                         # the human placing objects in the bin
  enabled: true
  first_delay: [0.5, 2.0]         # s after start, uniform
  delay: [1.0, 6.0]               # s between placements, uniform
  margin: 0.04                    # min gap between footprints (> finger thickness + opening slack: nominal picks never touch a neighbour)
  yaw_range: [-3.141592653589793, 3.141592653589793]
  max_attempts: 500

anomalies:                        # scripted co-worker's anomalies (sim/anomalies.py); OFF for nominal runs
  enabled: false
  scenario: none                  # none (only sim.inject) | random (probabilities below) | exp3 | exp3_wc
  scenario_index: -1              # exp3*: entry of the set (-1: drawn from the seed)
  visit: 0                        # exp3*: which visit of the node (pick cycle, 0-based; -1: drawn)
  max_per_trial: 1                # random: cap on drawn anomalies
  probabilities:                  # random: per node visit, per class
    1: {HC: 0.1}
    2: {HC: 0.05, "NO": 0.1, TC: 0.1}   # quote NO: YAML 1.1 reads it as false
    3: {HC: 0.05, OS: 0.1}
    4: {HC: 0.05, OS: 0.1, WC: 0.05}
    5: {HC: 0.1}
  monitor_timeout: 15.0           # s an injected anomaly may take to happen (else it is listed as missed)
  hc_delay: [0.1, 0.75]           # onset: fraction of the node's trajectory duration
  hc_force: [10.0, 45.0]          # N peak of the half-sine push
  hc_duration: [0.15, 0.5]        # s
  hc_tool_probability: 0.55       # push on the gripper (else on the arm links) ...
  hc_held_object_probability: 0.3 # ... or, while holding, on the held object
  hc_tool_force_scale: 0.45       # gripper/object pushes: hc_force x this (a hand meets the tool more gently)
  hc_lever: [0.2, 0.5]            # m: arm-link pushes land this far up the forearm (tool -z)
  hc_vertical: 0.3                # max vertical share of the push direction
  tc_delay: [0.0, 0.15]           # the co-worker places the neighbour early in the descent
  tc_overlap: [0.006, 0.012]      # m the neighbour reaches past the finger's centre line (capped by the target)
  tc_transient: true              # accidental: once the robot backs off, the co-worker takes the neighbour away (back later)
  wc_flap_stays: false            # false: the co-worker folds a raised flap back at the next move-to-pre-pick; true: it
                                  # stays for the whole run (a wall every later object meets: persistent, Exp. 4b)
  os_delay: [0.4, 0.8]            # late enough that the second before the slip is all holding
  os_grip_ratio: [0.7, 1.05]      # grip friction / what the object's weight needs (< 1 slips at once; > 1 on the move's inertia)
  no_delay: [0.2, 0.8]
  no_knock_probability: 0.4       # knocked to another spot in the bin (else taken away)
  no_requeue: true                # a taken-away object is put back into the bin later (last in the queue)
  wc_depth: [0.01, 0.08]          # m the flap top reaches above the lowest point crossing the wall
  brush_rate: 0.0                 # nominal (unlabelled) light brushes on the arm per s of a node
  brush_force: [2.0, 7.0]
  brush_duration: [0.1, 0.4]
  glitch_rate: 0.0                # nominal FT noise bursts per s of a node
  glitch_std: [1.0, 4.0]
  glitch_duration: [0.03, 0.3]

camera:                           # Baxter's left hand camera, rendered by MuJoCo (sim/mj_camera.py; docs/mock_baxter.md)
  enabled: false                  # off: nothing rendered (the physics is the same either way: the camera renders its own copy of the scene)
  pose: [0.66, -0.155, 0.80, 0.0, 0.7071067811865476, -0.7071067811865476, 0.0]
                                  # optical frame (z along the view, x right, y down the image) in the base frame:
                                  # 1 m above the table, looking straight down at the bin (image left) and the box (right)
  width: 1280                     # px (Baxter's hand cameras: 1280 x 800)
  height: 800
  vertical_fov: 0.767944870877505   # rad (44 deg) -> fx = fy = 990.0 px, principal point at the image centre;
                                  # the table seen 1.29 m across: the bin and the box with 9 cm to spare
  distortion: [-0.06, 0.03, 0.0004, -0.0003, 0.0]   # plumb bob k1 k2 p1 p2 k3 (the rendered image is warped with it)
  rate: 5.0                       # Hz of sim time: the camera thread's frame grid
  exposure: 0.015                 # s: motion blur = the image motion over this
  gain_std: 0.04                  # per-frame lighting gain ~ N(1, gain_std)
  offset_std: 3.0                 # per-frame lighting offset ~ N(0, offset_std) grey levels
  noise_std: 2.0                  # Gaussian sensor noise (grey levels, per pixel and channel)
  tag_margin: 0.002               # m of face left free around a printed tag; tags (AprilTag 36h11, black-square
                                  # edge world.tag_size) shrink to fit narrower faces (sim/mj_scene.py tag_layout)
  tag_ids: {}                     # {object: [top, +x, -x, +y, -y]} (-1: no tag); unlisted objects: their tag_id on top,
                                  # 10 * tag_id + 1..4 on the sides (tea_box: 1, 11, 12, 13, 14); every id unique
