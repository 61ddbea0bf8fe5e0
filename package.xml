<?xml version="1.0"?>
<package format="3">
  <name>ravven_tag</name>
  <version>0.1.0</version>
  <description>
    Streaming AprilTag localization for UAVs: the thesis "Ravven Tag CCA" pipeline
    (integer front end: grayscale, Gaussian, CORDIC gradient, Kirsch, hysteresis binarization,
    single-pass connected-component segmenter) as a ROS-free core plus ROS 1 nodelets.
  </description>
  <maintainer email="engineering@ravven.dev">ravven_tag engineers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <depend>roscpp</depend>
  <depend>nodelet</depend>
  <depend>pluginlib</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>image_transport</depend>
  <depend>cv_bridge</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_eigen</depend>
  <depend>tf2_geometry_msgs</depend>
  <depend>dynamic_reconfigure</depend>
  <depend>diagnostic_updater</depend>
  <depend>message_filters</depend>
  <depend>image_geometry</depend>
  <depend>visualization_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>rosbag</depend>
  <depend>eigen</depend>
  <depend>libopencv-dev</depend>
  <depend>apriltag</depend>
  <depend>yaml-cpp</depend>

  <build_depend>message_generation</build_depend>
  <exec_depend>message_runtime</exec_depend>

  <exec_depend>rostest</exec_depend>
  <test_depend>roslaunch</test_depend>
  <test_depend>rosunit</test_depend>
  <test_depend>gtest</test_depend>

  <export>
    <nodelet plugin="${prefix}/nodelet_plugins.xml"/>
  </export>
</package>
