<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>salt_camera</name>
  <version>0.1.0</version>
  <description>SALT-ROS optional camera mode: LiDAR-camera association and image-guided label refinement</description>
  <maintainer email="salt-ros@example.invalid">SALT-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages only; the PyPI dependencies are in pyproject.toml (pinned in requirements.txt). -->
  <exec_depend>salt_common</exec_depend>
  <exec_depend>salt_segmentation</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>salt_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
