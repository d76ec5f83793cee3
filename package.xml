<?xml version="1.0"?>
<package format="3">
  <name>smach_recovery</name>
  <version>0.1.0</version>
  <description>
    Introspection and recovery for SMACH manipulation tasks: DMP skill nodes, a
    mock Baxter simulator, sHDP-VAR-HMM anomaly identification and classification
    over a Redis rolling buffer, and a recovery critic that grows the task graph.
  </description>
  <maintainer email="maintainers@smach-recovery.org">smach_recovery maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_depend>actionlib_msgs</build_depend>
  <build_depend>geometry_msgs</build_depend>
  <build_depend>sensor_msgs</build_depend>
  <build_depend>std_msgs</build_depend>
  <build_depend>std_srvs</build_depend>

  <exec_depend>message_runtime</exec_depend>
  <exec_depend>actionlib</exec_depend>
  <exec_depend>actionlib_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>roscpp</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <!-- Python libraries (rosdep keys; Debian packages of the same names) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-redis</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>   <!-- figures of the introspection evaluation -->
  <exec_depend>python3-sklearn</exec_depend>      <!-- for hmmlearn (PyPI, requirements.txt): the real-data benchmark's peer -->
  <exec_depend>python3-opencv</exec_depend>       <!-- the mock hand camera's lens model (sim/mj_camera.py) -->
  <exec_depend>apriltag</exec_depend>             <!-- libapriltag: the tags' bitmaps for the mock camera (ctypes) -->
  <exec_depend>python3-apriltag</exec_depend>     <!-- the AprilTag goal node's detector (vision/detector.py) -->
  <exec_depend>graphviz</exec_depend>             <!-- dot: graph show draws the learned task graph -->
  <exec_depend>python3-distributed</exec_depend>  <!-- Dask: the report's jobs on a cluster (experiments/jobs.py) -->
  <!-- the executive; here it comes from PyPI standalone-smach (requirements.txt), which
       installs the same `smach` module as the ROS package -->
  <exec_depend>smach</exec_depend>
  <!-- the rolling buffer's local server (scripts/redis_buffer_server) -->
  <exec_depend>redis-server</exec_depend>
  <!-- movement-primitives (skills/dmp.py) has no rosdep key: it comes from PyPI (requirements.txt) -->
  <!-- mujoco (the mock Baxter's physics, sim/mj_*.py) has no rosdep key either: PyPI (requirements.txt) -->

  <test_depend>rostest</test_depend>
</package>
