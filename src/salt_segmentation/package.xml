<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>salt_segmentation</name>
  <version>0.1.0</version>
  <description>SALT-ROS segmentation: baseline labeler, prompts, segmenter backends, NMS, label output</description>
  <maintainer email="salt-ros@example.invalid">SALT-ROS developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages only; the PyPI dependencies are in pyproject.toml (pinned in requirements.txt). -->
  <exec_depend>salt_common</exec_depend>
  <exec_depend>salt_ground</exec_depend>
  <exec_depend>salt_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
