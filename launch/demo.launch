<!-- The synthetic flight (make_flight_bag) played into the detector: rosbag play publishes
     /camera/image_raw and /camera/camera_info and the ground truth map -> camera on /tf, the
     pipeline (namespace ravven_tag) adds camera -> tag_<id>. The bag's /tf_static
     (map -> tag_<id>, the true tag poses) is remapped to /flight/ground_truth/tf_static: played on
     /tf_static it would give every tag frame two parents. scripts/demo_flight.sh wraps this.
       rosrun ravven_tag make_flight_bag /tmp/ravven_tag_flight.bag
       roslaunch ravven_tag demo.launch bag:=/tmp/ravven_tag_flight.bag backend:=chain -->
<launch>
  <arg name="bag" default="/tmp/ravven_tag_flight.bag" doc="a bag from make_flight_bag"/>
  <arg name="backend" default="fused" doc="chain | fused | apriltag3"/>
  <arg name="rate" default="1.0" doc="playback rate factor"/>
  <arg name="delay" default="3.0" doc="seconds between advertising and playing (the pipeline subscribes)"/>
  <arg name="loop" default="false"/>
  <arg name="ground_truth_tf" default="true" doc="play the bag's map -> camera on /tf"/>
  <arg name="output" default="screen"/>
  <arg name="_loop_flag" value="$(eval '--loop' if loop else '')"/>

  <include file="$(find ravven_tag)/launch/pipeline.launch" ns="ravven_tag">
    <arg name="backend" value="$(arg backend)"/>
    <arg name="image" value="/camera/image_raw"/>
    <arg name="camera_info" value="/camera/camera_info"/>
    <arg name="output" value="$(arg output)"/>
  </include>

  <!-- required: the launch ends when the bag does (unless it loops). -->
  <node pkg="rosbag" type="play" name="flight_player" required="$(eval not loop)" output="$(arg output)"
        args="--quiet -d $(arg delay) -r $(arg rate) $(arg _loop_flag) $(arg bag)">
    <remap from="/tf_static" to="/flight/ground_truth/tf_static"/>
    <remap unless="$(arg ground_truth_tf)" from="/tf" to="/flight/ground_truth/tf"/>
  </node>
</launch>
