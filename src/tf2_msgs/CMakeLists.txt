# tf2_msgs/TFMessage only: the ROS 2 Jazzy wheels the venv installs have no tf2_msgs, and `salt live`
# reads /tf_static (the LiDARs' extrinsics by frame_id). Same package, message name and definition as
# ROS 2's geometry2/tf2_msgs, so it matches real tf2 publishers (type name and type hash).
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
