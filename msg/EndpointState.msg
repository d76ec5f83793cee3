# Layout of baxter_core_msgs/EndpointState: the end-effector state in the base frame.
Header header
geometry_msgs/Pose pose
geometry_msgs/Twist twist
geometry_msgs/Wrench wrench
