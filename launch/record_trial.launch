<launch>
  <!-- One recorded trial (paper, Appendix B): the kitting task on the mock Baxter with online
       introspection, recorded into <root>/experiment_at_<time>/record.bag (sensor topics, skill
       tag, /anomaly_detection_signal) plus anomaly_labels.txt (the mock's ground truth).
       Extract datasets from such folders with `python3 -m smach_recovery dataset extract`. -->
  <arg name="root"/>
  <arg name="skills_dir"/>
  <arg name="models_dir" default=""/>
  <arg name="seed" default="0"/>
  <arg name="objects_total" default="6"/>
  <arg name="redis_port" default="6379"/>
  <arg name="required" default="true"/>

  <include file="$(find smach_recovery)/launch/kitting_demo.launch">
    <arg name="vision" value="false"/>   <!-- ground-truth goals: recordings for the introspection datasets -->
    <arg name="skills_dir" value="$(arg skills_dir)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="objects_total" value="$(arg objects_total)"/>
    <arg name="required" value="$(arg required)"/>
  </include>
  <include file="$(find smach_recovery)/launch/introspection.launch">
    <arg name="redis_port" value="$(arg redis_port)"/>
    <arg name="models_dir" value="$(arg models_dir)"/>
  </include>
  <node pkg="smach_recovery" type="trial_recorder" name="trial_recorder" output="screen">
    <param name="root" value="$(arg root)"/>
  </node>
</launch>
