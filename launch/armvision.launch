<!-- The world, the estimator and the follower together:
       ROS_PACKAGE_PATH=$PWD roslaunch armvision armvision.launch [variant:=black] [avoid_box:=true]
     (from the repository's root, after `make ros-setup`; docs/ros.md says more). -->
<launch>
  <arg name="variant" default="colour" doc="colour, or black (the arm of task 4.3)"/>
  <arg name="target_motion" default="true" doc="move the sphere and box on S(t), B(t) until commanded"/>
  <arg name="follow" default="true" doc="start the follower (it commands the arm)"/>
  <arg name="avoid_box" default="false" doc="the follower keeps away from the box (task 4.2)"/>

  <node if="$(arg target_motion)" name="armvision_world" pkg="armvision" type="armvision_ros"
        args="world --variant $(arg variant)" output="screen" required="true"/>
  <node unless="$(arg target_motion)" name="armvision_world" pkg="armvision" type="armvision_ros"
        args="world --variant $(arg variant) --no-target-motion" output="screen" required="true"/>

  <node name="armvision_estimate" pkg="armvision" type="armvision_ros"
        args="estimate --variant $(arg variant)" output="screen"/>

  <group if="$(arg follow)">
    <node unless="$(arg avoid_box)" name="armvision_follow" pkg="armvision" type="armvision_ros"
          args="follow" output="screen"/>
    <node if="$(arg avoid_box)" name="armvision_follow" pkg="armvision" type="armvision_ros"
          args="follow --avoid-box" output="screen"/>
  </group>
</launch>
