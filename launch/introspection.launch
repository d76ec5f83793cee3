<launch>
  <!-- Online introspection: a local redis-server and the feature buffer node (features at
       `rate` Hz into a Redis Stream holding the last `retention` seconds). -->
  <arg name="redis_port" default="6379"/>
  <arg name="rate" default="200"/>
  <arg name="retention" default="10"/>

  <node pkg="smach_recovery" type="redis_buffer_server" name="redis" args="$(arg redis_port)" output="log"
        required="true"/>
  <node pkg="smach_recovery" type="feature_buffer" name="feature_buffer" output="log">
    <param name="redis_port" value="$(arg redis_port)" type="int"/>
    <param name="rate" value="$(arg rate)" type="double"/>
    <param name="retention" value="$(arg retention)" type="double"/>
  </node>
</launch>
