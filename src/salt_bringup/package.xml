<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>salt_bringup</name>
  <version>0.1.0</version>
  <description>SALT-ROS: the salt command, graph orchestration, bag player and output writer</description>
  <maintainer email="salt-ros@example.invalid">SALT-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages only; the PyPI dependencies are in pyproject.toml (pinned in requirements.txt). -->
  <exec_depend>salt_common</exec_depend>
  <exec_depend>salt_aggregation</exec_depend>
  <exec_depend>salt_alignment</exec_depend>
  <exec_depend>salt_ground</exec_depend>
  <exec_depend>salt_segmentation</exec_depend>
  <exec_depend>salt_camera</exec_depend>
  <exec_depend>salt_eval</exec_depend>
  <exec_depend>salt_sim</exec_depend>
  <exec_depend>salt_ui</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>salt_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
