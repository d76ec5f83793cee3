<launch>
  <!-- The recovery critic: /recovery_critic/decide and /recovery_critic/outcome
       (smach_recovery.ros.critic_node). Respawned if it dies; its counts are in `state_path`,
       so the respawned critic continues where it was. -->
  <arg name="policies" default="$(find smach_recovery)/config/recovery.yaml"/>
  <arg name="state_path" default=""/>     <!-- empty: $ROS_HOME/smach_recovery/recovery_critic_state.json -->
  <arg name="seed" default=""/>           <!-- empty: the seed of `policies` -->
  <arg name="graph_path" default=""/>     <!-- empty: the kitting graph -->
  <arg name="store_dir" default=""/>      <!-- the learned graph's store (followed as teaching grows it) -->
  <arg name="no_policy" default=""/>      <!-- ask | reenact | halt; empty: the one in `policies` -->
  <arg name="policy_path" default=""/>    <!-- the learned policy (operator answers); empty: beside the store or the state file -->
  <arg name="respawn_delay" default="1"/> <!-- s -->

  <node pkg="smach_recovery" type="recovery_critic" name="recovery_critic" output="log"
        respawn="true" respawn_delay="$(arg respawn_delay)">
    <param name="policies" value="$(arg policies)"/>
    <param name="state_path" value="$(arg state_path)"/>
    <param if="$(eval seed != '')" name="seed" value="$(arg seed)" type="int"/>
    <param name="graph_path" value="$(arg graph_path)"/>
    <param name="store_dir" value="$(arg store_dir)"/>
    <param name="no_policy" value="$(arg no_policy)"/>
    <param name="policy_path" value="$(arg policy_path)"/>
  </node>
</launch>
