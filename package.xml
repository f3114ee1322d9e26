<?xml version="1.0"?>
<!-- Makes this repository a ROS package, so that roslaunch finds armvision's nodes:
     ROS_PACKAGE_PATH=$PWD roslaunch armvision armvision.launch   (see docs/ros.md) -->
<package format="2">
  <name>armvision</name>
  <version>0.1.0</version>
  <description>The two-camera robot vision and control coursework's world, estimators and controller as ROS 1 nodes.</description>
  <maintainer email="armvision@example.org">armvision</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>message_filters</exec_depend>
</package>
