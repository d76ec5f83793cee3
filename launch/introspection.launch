<launch>
  <!-- Online introspection: a local redis-server, the feature buffer node (features at `rate` Hz
       into a Redis Stream holding the last `retention` seconds; with `models_dir`, each node's
       forward-gradient detector publishing /anomaly_detection_signal) and, with `models_dir`,
       the /anomaly_classification service. -->
  <arg name="redis_port" default="6379"/>
  <arg name="rate" default="200"/>
  <arg name="retention" default="10"/>
  <arg name="models_dir" default=""/>
  <arg name="max_latency" default="0.25"/>  <!-- s a silent sensor is waited for (in data time) before its last value is held -->
  <arg name="max_future" default="0.5"/>    <!-- s a sample or skill tag may be stamped after the node's clock -->
  <arg name="max_age" default="120"/>       <!-- s it may be stamped before it (older: rejected as stale; a robot on an overloaded machine can lag by tens of s) -->

  <!-- a killed redis-server is respawned (empty); the nodes reconnect by themselves -->
  <node pkg="smach_recovery" type="redis_buffer_server" name="redis" args="$(arg redis_port)" output="log"
        respawn="true" respawn_delay="1"/>
  <node pkg="smach_recovery" type="feature_buffer" name="feature_buffer" output="log">
    <param name="redis_port" value="$(arg redis_port)" type="int"/>
    <param name="rate" value="$(arg rate)" type="double"/>
    <param name="retention" value="$(arg retention)" type="double"/>
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="max_latency" value="$(arg max_latency)" type="double"/>
    <param name="max_future" value="$(arg max_future)" type="double"/>
    <param name="max_age" value="$(arg max_age)" type="double"/>
  </node>
  <node if="$(eval models_dir != '')" pkg="smach_recovery" type="anomaly_classification"
        name="anomaly_classification" output="log">
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="redis_port" value="$(arg redis_port)" type="int"/>
    <param name="rate" value="$(arg rate)" type="double"/>
  </node>
</launch>
