<launch>
  <!-- Kinesthetic teaching on the mock Baxter: a scripted human-like teacher moves
       the arm through the 5 kitting skills while rosbag records the demonstration. -->
  <arg name="bag"/>
  <arg name="status_path" default=""/>
  <arg name="required" default="true"/>   <!-- end the launch when teaching ends (false in rostests) -->
  <arg name="seed" default="1"/>
  <arg name="teacher_seed" default="7"/>
  <arg name="world_config" default="$(find smach_recovery)/config/mock_baxter.yaml"/>
  <arg name="task_config" default="$(find smach_recovery)/config/task.yaml"/>
  <arg name="wrench_rate" default="1000"/>
  <arg name="tactile_rate" default="1000"/>
  <arg name="topics" default="/robot/limb/right/endpoint_state /smach_recovery/skill_tag
       /robotiq_force_torque_wrench /TactileSensor4/StaticData /TactileSensor4/Dynamic
       /robot/end_effector/right_gripper/state"/>

  <include file="$(find smach_recovery)/launch/mock_baxter.launch">
    <arg name="config" value="$(arg world_config)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="wrench_rate" value="$(arg wrench_rate)"/>
    <arg name="tactile_rate" value="$(arg tactile_rate)"/>
  </include>

  <node pkg="rosbag" type="record" name="demo_recorder" output="log"
        args="-O $(arg bag) $(arg topics)"/>

  <node pkg="smach_recovery" type="teach_skills" name="teacher" output="screen" required="$(arg required)">
    <param name="config" value="$(arg task_config)"/>
    <param name="seed" value="$(arg teacher_seed)" type="int"/>
    <param name="status_path" value="$(arg status_path)"/>
  </node>
</launch>
