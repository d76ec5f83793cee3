<launch>
  <!-- The kitting task on the mock Baxter: 6 objects from the collection bin into the box.
       recovery:=true adds online introspection (redis, features, detectors, classification),
       the recovery critic, and runs the task with the recovery loop (docs/recovery.md). -->
  <arg name="skills_dir"/>
  <arg name="summary_path" default=""/>
  <arg name="graph_path" default=""/>
  <arg name="seed" default="0"/>
  <arg name="objects_total" default="6"/>
  <arg name="world_config" default="$(find smach_recovery)/config/mock_baxter.yaml"/>
  <arg name="world_overlay" default=""/>   <!-- a YAML merged over world_config, e.g. config/demo_anomalies.yaml -->
  <arg name="task_config" default="$(find smach_recovery)/config/task.yaml"/>
  <arg name="wrench_rate" default="1000"/>
  <arg name="tactile_rate" default="1000"/>
  <arg name="endpoint_rate" default="100"/>
  <arg name="required" default="true"/>   <!-- end the launch when the task ends (false in rostests) -->
  <arg name="recovery" default="false"/>
  <arg name="modality" default="imperfect"/>   <!-- imperfect | perfect (the mock's true classes) -->
  <arg name="models_dir" default=""/>          <!-- the introspection bundle (recovery:=true needs one) -->
  <arg name="redis_port" default="6379"/>
  <arg name="critic_state_path" default=""/>
  <arg name="store_dir" default=""/>   <!-- the learned task graph's store (reused by the next run) -->
  <arg name="teach" default="false"/>  <!-- a persistent anomaly pauses for a demonstration (needs store_dir) -->
  <arg name="operator" default="$(arg teach)"/>   <!-- the mock world's scripted operator answers it -->
  <arg name="operator_seed" default="11"/>
  <arg name="teach_timeout" default="600"/>   <!-- s the task waits for a demonstration -->
  <!-- a pair without a re-enactment policy: ask the operator (when one runs), else re-enact its own behaviour -->
  <arg name="no_policy" default="$(eval 'ask' if arg('operator') else 'reenact')"/>
  <arg name="policies" default="$(find smach_recovery)/config/recovery.yaml"/>
  <arg name="ask_timeout" default="600"/>     <!-- s the task waits for the operator's answer -->
  <arg name="vision" default="true"/>   <!-- goals from the hand camera (AprilTag goal node); false: the
                                             mock's ground-truth tf, for experiments that isolate the rest -->

  <include file="$(find smach_recovery)/launch/mock_baxter.launch">
    <arg name="config" value="$(arg world_config)"/>
    <arg name="overlay" value="$(arg world_overlay)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="wrench_rate" value="$(arg wrench_rate)"/>
    <arg name="tactile_rate" value="$(arg tactile_rate)"/>
    <arg name="endpoint_rate" value="$(arg endpoint_rate)"/>
    <arg name="camera" value="$(arg vision)"/>
    <arg name="ground_truth_tf" value="$(eval not arg('vision'))"/>
  </include>

  <node if="$(arg vision)" pkg="smach_recovery" type="apriltag_goals" name="apriltag_goals" output="log">
    <!-- OpenBLAS's idle worker spins: with its default 2 threads the node took 70 % of a core, with 1 about 20 % -->
    <env name="OPENBLAS_NUM_THREADS" value="1"/>
    <param name="world_config" value="$(arg world_config)"/>
    <param name="world_overlay" value="$(arg world_overlay)"/>
  </node>

  <node pkg="smach_recovery" type="topic_rate_monitor" name="topic_rate_monitor" output="log"/>

  <group if="$(arg recovery)">
    <include file="$(find smach_recovery)/launch/introspection.launch">
      <arg name="models_dir" value="$(arg models_dir)"/>
      <arg name="redis_port" value="$(arg redis_port)"/>
      <arg name="store_dir" value="$(arg store_dir)"/>
    </include>
    <include file="$(find smach_recovery)/launch/recovery.launch">
      <arg name="state_path" value="$(arg critic_state_path)"/>
      <arg name="store_dir" value="$(arg store_dir)"/>
      <arg name="no_policy" value="$(arg no_policy)"/>
      <arg name="policies" value="$(arg policies)"/>
    </include>
    <node if="$(arg operator)" pkg="smach_recovery" type="scripted_operator" name="scripted_operator" output="log">
      <param name="seed" value="$(arg operator_seed)" type="int"/>
    </node>
  </group>

  <node pkg="smach_recovery" type="kitting_task" name="kitting_task" output="screen" required="$(arg required)">
    <param name="config" value="$(arg task_config)"/>
    <param name="skills_dir" value="$(arg skills_dir)"/>
    <param name="summary_path" value="$(arg summary_path)"/>
    <param name="graph_path" value="$(arg graph_path)"/>
    <param name="objects_total" value="$(arg objects_total)" type="int"/>
    <param name="recovery" value="$(arg recovery)" type="bool"/>
    <param name="modality" value="$(arg modality)"/>
    <param name="store_dir" value="$(arg store_dir)"/>
    <param name="teach" value="$(arg teach)" type="bool"/>
    <param name="teach_timeout" value="$(arg teach_timeout)" type="double"/>
    <param name="ask_timeout" value="$(arg ask_timeout)" type="double"/>
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="vision" value="$(arg vision)" type="bool"/>
  </node>
</launch>
