<launch>
  <!-- The mock Baxter: simulation core + the real robot's topics, action, services and tf. -->
  <arg name="config" default="$(find smach_recovery)/config/mock_baxter.yaml"/>
  <arg name="overlay" default=""/>    <!-- a YAML deep-merged over `config` (e.g. config/demo_anomalies.yaml) -->
  <arg name="seed" default="0"/>
  <arg name="wrench_rate" default="1000"/>
  <arg name="tactile_rate" default="1000"/>
  <arg name="endpoint_rate" default="100"/>
  <arg name="loop_rate" default="100"/>
  <arg name="output" default="log"/>
  <arg name="camera" default="false"/>           <!-- render the left hand camera (sensor_msgs/Image, 5 fps) -->
  <arg name="ground_truth_tf" default="true"/>   <!-- the objects' and box's true frames on tf -->

  <node pkg="smach_recovery" type="mock_baxter" name="mock_baxter" output="$(arg output)" required="true">
    <param name="config" value="$(arg config)"/>
    <param name="overlay" value="$(arg overlay)"/>
    <param name="seed" value="$(arg seed)" type="int"/>
    <param name="rates/wrench" value="$(arg wrench_rate)" type="int"/>
    <param name="rates/tactile_static" value="$(arg tactile_rate)" type="int"/>
    <param name="rates/tactile_dynamic" value="$(arg tactile_rate)" type="int"/>
    <param name="rates/endpoint_state" value="$(arg endpoint_rate)" type="int"/>
    <param name="loop_rate" value="$(arg loop_rate)" type="double"/>
    <param name="camera" value="$(arg camera)" type="bool"/>
    <param name="ground_truth_tf" value="$(arg ground_truth_tf)" type="bool"/>
  </node>
</launch>
