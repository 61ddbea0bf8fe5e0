<!-- Stage 9 `localize` on one camera: the detector of pipeline.launch (any backend) and the
     ravven_tag/Localizer beside it in the same manager (tag_detections passed as shared pointers,
     never serialized). Frames, parameters and the MAVROS set-up: docs/localization.md. Example:
       roslaunch ravven_tag localizer.launch map_file:=$HOME/maps/room.yaml \
         image:=/camera/image_raw camera_info:=/camera/camera_info mavros:=true
     The camera -> base_link extrinsic must be on tf (robot_state_publisher or a
     static_transform_publisher base_link -> <camera optical frame>), or assume_camera_is_base:=true. -->
<launch>
  <arg name="map_file" default="$(find ravven_tag)/test/data/tags_apriltag_ros.yaml"
       doc="the tag map (apriltag_ros tags.yaml or the native format, docs/tag_map.md); the default is a test map, for a dry run only"/>
  <arg name="backend" default="fused" doc="chain | fused | apriltag3 (pipeline.launch)"/>
  <arg name="image" default="image"/>
  <arg name="camera_info" default="camera_info"/>
  <arg name="tags" default="$(find ravven_tag)/launch/tags_flight.yaml"
       doc="the detector's families / tag sizes (pipeline.launch)"/>
  <arg name="manager" default="ravven_tag_manager"/>
  <arg name="start_manager" default="true"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="odom_frame" default="" doc="set (e.g. odom) when odom -> base_link exists: map -> odom is published instead (REP-105)"/>
  <arg name="publish_tf" default="true"/>
  <arg name="publish_odometry" default="false"/>
  <arg name="assume_camera_is_base" default="false"/>
  <arg name="corner_sigma_px" default="0.2" doc="nominal corner noise of the detector, pixels (the covariance scales with its square), blended with the fit's residuals (sigma_prior_dof)"/>
  <arg name="sigma_prior_dof" default="8" doc="weight of corner_sigma_px against the residuals of the joint fit, in residual coordinates (8: one tag); mean NEES 5.97 fused / 6.76 AprilTag 3 on the flight bag (localize_bench)"/>
  <arg name="sigma_from_residual" default="true" doc="false: the covariance uses corner_sigma_px alone"/>
  <arg name="mavros" default="false" doc="true: ~pose goes to /mavros/vision_pose/pose_cov"/>
  <arg name="output" default="screen"/>

  <!-- The detector's own camera -> tag tf is off by default here: with a map, the tags are
       static frames of `map`, and camera -> tag_<id> would compete with them. -->
  <arg name="detector_tf" default="false"/>

  <include file="$(find ravven_tag)/launch/pipeline.launch">
    <arg name="backend" value="$(arg backend)"/>
    <arg name="image" value="$(arg image)"/>
    <arg name="camera_info" value="$(arg camera_info)"/>
    <arg name="tags" value="$(arg tags)"/>
    <arg name="manager" value="$(arg manager)"/>
    <arg name="start_manager" value="$(arg start_manager)"/>
    <arg name="publish_tf" value="$(arg detector_tf)"/>
    <arg name="output" value="$(arg output)"/>
  </include>

  <node pkg="nodelet" type="nodelet" name="localizer" args="load ravven_tag/Localizer $(arg manager)"
        output="$(arg output)">
    <remap from="camera_info" to="$(arg camera_info)"/>
    <remap if="$(arg mavros)" from="~pose" to="/mavros/vision_pose/pose_cov"/>
    <param name="map_file" value="$(arg map_file)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="odom_frame" value="$(arg odom_frame)"/>
    <param name="publish_tf" value="$(arg publish_tf)"/>
    <param name="publish_odometry" value="$(arg publish_odometry)"/>
    <param name="assume_camera_is_base" value="$(arg assume_camera_is_base)"/>
    <param name="corner_sigma_px" value="$(arg corner_sigma_px)"/>
    <param name="sigma_prior_dof" value="$(arg sigma_prior_dof)"/>
    <param name="sigma_from_residual" value="$(arg sigma_from_residual)"/>
  </node>
</launch>
