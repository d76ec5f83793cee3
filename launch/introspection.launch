<launch>
  <!-- Online introspection: a local redis-server, the feature buffer node (features at `rate` Hz
       into a Redis Stream holding the last `retention` seconds; with `models_dir`, each node's
       forward-gradient detector publishing /anomaly_detection_signal) and, with `models_dir`,
       the /anomaly_classification service.
       Every default is in `settings` (config/introspection.yaml, which says why each is what it is);
       an arg left empty takes the file's value, a non-empty one overrides it. -->
  <arg name="settings" default="$(find smach_recovery)/config/introspection.yaml"/>
  <arg name="redis_port" default="6379"/>   <!-- = buffer.redis_port of the settings file; the redis-server needs it here -->
  <arg name="models_dir" default=""/>
  <arg name="rate" default=""/>             <!-- Hz; empty: features.rate -->
  <arg name="retention" default=""/>        <!-- s kept in Redis; empty: buffer.retention -->
  <arg name="max_latency" default=""/>      <!-- s a silent sensor is waited for (in data time) before its last value is held -->
  <arg name="max_future" default=""/>       <!-- s a sample or skill tag may be stamped after the node's clock -->
  <arg name="max_age" default=""/>          <!-- s it may be stamped before it (older: rejected as stale) -->
  <arg name="max_wait" default=""/>         <!-- s the classification waits for the post-window; empty: classification.max_wait -->
  <arg name="store_dir" default=""/>        <!-- the learned graph's store: adaptive nodes get conservative detectors -->

  <!-- a killed redis-server is respawned (empty); the nodes reconnect by themselves -->
  <node pkg="smach_recovery" type="redis_buffer_server" name="redis" args="$(arg redis_port)" output="log"
        respawn="true" respawn_delay="1"/>
  <node pkg="smach_recovery" type="feature_buffer" name="feature_buffer" output="log">
    <param name="settings" value="$(arg settings)"/>
    <param name="redis_port" value="$(arg redis_port)" type="int"/>
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="store_dir" value="$(arg store_dir)"/>
    <param if="$(eval rate != '')" name="rate" value="$(arg rate)" type="double"/>
    <param if="$(eval retention != '')" name="retention" value="$(arg retention)" type="double"/>
    <param if="$(eval max_latency != '')" name="max_latency" value="$(arg max_latency)" type="double"/>
    <param if="$(eval max_future != '')" name="max_future" value="$(arg max_future)" type="double"/>
    <param if="$(eval max_age != '')" name="max_age" value="$(arg max_age)" type="double"/>
  </node>
  <!-- respawned if it dies: a task holding on a flag retries the classification until it is back -->
  <node if="$(eval models_dir != '')" pkg="smach_recovery" type="anomaly_classification"
        name="anomaly_classification" output="log" respawn="true" respawn_delay="1">
    <param name="settings" value="$(arg settings)"/>
    <param name="models_dir" value="$(arg models_dir)"/>
    <param name="store_dir" value="$(arg store_dir)"/>
    <param name="redis_port" value="$(arg redis_port)" type="int"/>
    <param if="$(eval rate != '')" name="rate" value="$(arg rate)" type="double"/>
    <param if="$(eval max_wait != '')" name="max_wait" value="$(arg max_wait)" type="double"/>
  </node>
</launch>
