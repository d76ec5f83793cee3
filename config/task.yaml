# The kitting task's configuration (rosparam YAML, loaded by kitting_task / teach_skills).
# `cell` is what the task knows about the work cell. With the mock Baxter it must agree
# with config/mock_baxter.yaml (test/unit/task/test_config_consistency.py checks it);
# on a real robot, measure it.
objects_total: 6
base_frame: base
connect_timeout: 30.0      # s to wait for the robot's action/service/topics
wait_for_object: 60.0      # s pre-pick waits for the co-worker to put an object in the bin

trajectory:
  dt: 0.01                 # s between trajectory points sent to the arm
  max_linear_speed: 0.45   # m/s: a skill's duration is stretched so its rollout stays below this

gripper:
  open_width: 0.10         # m
  close_width: 0.0         # m (closing stops on the object)
  verify_grasp: true       # a pick whose gripper closed on nothing fails at once (the gripper's own
                           # check); false leaves a no-object grasp to the introspection, as in the paper

cell:
  workspace:
    lower: [0.20, -0.90, -0.26]
    upper: [1.10, 0.60, 0.65]
  bin:
    lower: [0.50, -0.12]   # x, y of the collection bin on the table
    upper: [0.85, 0.40]
  box:
    frame: packaging_box   # tf frame at the centre of the box's inner floor
    wall_height: 0.11
    # slot centres in the box frame: 3 x 2 grid over the 0.38 x 0.30 inner floor
    slots:
      - [-0.125, -0.075, 0.0]
      - [0.000, -0.075, 0.0]
      - [0.125, -0.075, 0.0]
      - [-0.125, 0.075, 0.0]
      - [0.000, 0.075, 0.0]
      - [0.125, 0.075, 0.0]
  object_prefix: object_
  hover_height: 0.15       # pre-pick: m above the grasp point ...
  transit_z: 0.17          # ... but never below this z (m, base): a held object clears the tallest one in the bin
  grasp_offset_z: 0.0      # grasp point relative to the object centroid
  grasp_max_depth: 0.065   # ... but the pads' centre at most this far below the object's top (the palm
                           # clears a tall object's top by 1.25 cm)
  box_hover_clearance: 0.10  # move-to-box: m the held object's bottom clears the wall top
  place_clearance: 0.015   # place: m between the object's bottom and the floor at release
  objects:                 # the object catalogue (extents in m): grasp across the narrow side
    - {name: tea_box, size: [0.075, 0.062, 0.070]}
    - {name: cracker_box, size: [0.080, 0.060, 0.190]}
    - {name: juice_bottle, size: [0.079, 0.079, 0.204]}
    - {name: water_bottle, size: [0.065, 0.065, 0.210]}
    - {name: soap_box, size: [0.095, 0.065, 0.055]}
    - {name: spray_bottle, size: [0.068, 0.068, 0.230]}

vision:                    # goals from the camera (kitting_task ~vision; ros/apriltag_goal_node.py, docs/vision.md)
  max_age: 2.0             # s: an object or box frame older than this is not a goal ("no goal", with the reason);
                           # the camera path (render 0.1-0.3 s, niced below the physics, then detection) runs
                           # 0.3-1.5 s behind on this 2-core machine with the whole recovery stack up
  look_pose: [0.35, -0.15, 0.17, 0.0, 1.0, 0.0, 0.0]   # where the arm re-scans from: between the bin and
                           # the box, near the robot, at the transit height -- out of the camera's way
  rescan_settle: 1.0       # s waited there for fresh frames (5 at the camera's 5 fps)
  rescan_after: 2.0        # s with no object seen in the bin before pre-pick re-scans
  rescan_wait: 5.0         # s a re-scan keeps looking for the frame (the camera runs behind on a loaded
                           # machine: up to 2-3 s while a demonstration is learned) before it is no goal

recovery:                  # the recovery loop (task.recovery_state; docs/recovery.md)
  enabled: false           # kitting_task ~recovery / kitting_demo.launch recovery:= override it
  modality: imperfect      # imperfect: the classifier's label; perfect: the mock's true class (a flag that has one)
  max_rounds_per_object: 4 # recovery rounds for one object before the task halts (never a loop): the critic
                           # makes a pair persistent after 2 unresolved re-enactments, so 4 leaves room for
                           # one misread label before the teach (3 halted those: Exp. 4b, docs/recovery.md)
  max_resumes_in_a_row: 5  # false alarms resumed with no node reaching its milestone before the task halts
  reenact_after_false_alarms: 2  # false alarms resumed in one run of a node; its next `unknown` is re-enacted, not
                           # resumed (what keeps coming back is not a transient; 0: always resume)
  hold_timeout: 30.0       # s the robot holds while the classifier / critic service is away, then halts
  retry_period: 1.0        # s between retries of an unavailable service
  flag_grace: 0.5          # s a flag for the node that just ended still preempts the next one
