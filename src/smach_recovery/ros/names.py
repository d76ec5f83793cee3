"""Topic, service and action names (the real Baxter's where they exist)."""

ENDPOINT_STATE = "/robot/limb/right/endpoint_state"
WRENCH = "/robotiq_force_torque_wrench"
TACTILE_STATIC = "/TactileSensor4/StaticData"
TACTILE_DYNAMIC = "/TactileSensor4/Dynamic"
TRAJECTORY_ACTION = "/robot/limb/right/follow_cartesian_trajectory"
GRIPPER_COMMAND = "/robot/end_effector/right_gripper/command"
GRIPPER_STATE = "/robot/end_effector/right_gripper/state"
SKILL_TAG = "/smach_recovery/skill_tag"
ANOMALY_SIGNAL = "/anomaly_detection_signal"
WORLD_SUMMARY = "/mock_baxter/world_summary"
SENSOR_TOPICS = (ENDPOINT_STATE, WRENCH, TACTILE_STATIC, TACTILE_DYNAMIC)
RATE_MONITOR_RATES = "/topic_rate_monitor/rates"
