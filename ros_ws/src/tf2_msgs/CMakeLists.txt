# The tf2_msgs interfaces (ROS 2 Jazzy, geometry2 0.36), built here because no PyPI wheel carries
# them: /tf and /tf_static need `tf2_msgs/msg/TFMessage` under exactly this name for viewers
# (Foxglove, RViz) and tools. Same definitions as upstream, so the type hashes match. Under an
# apt ROS install the real package exists: skip this one (`colcon build --packages-skip tf2_msgs`).
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
