cmake_minimum_required(VERSION 3.16)
project(salt_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Scan.msg"
  "msg/Superframe.msg"
  "msg/PseudoImage.msg"
  "msg/SkippedFrame.msg"
  "msg/PointLabels.msg"
  "msg/StreamEnd.msg"
  "msg/FrameAck.msg"
  DEPENDENCIES std_msgs builtin_interfaces sensor_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
