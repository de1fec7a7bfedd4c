cmake_minimum_required(VERSION 3.16)
project(haptic_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(diagnostic_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/JointImpedanceCommand.msg"
  "msg/CartesianTarget.msg"
  "msg/ControllerState.msg"
  "msg/ContactEvent.msg"
  "msg/GlanceState.msg"
  "msg/ObjectBelief.msg"
  "srv/PlaceObject.srv"
  "srv/ResetSim.srv"
  "srv/GetSimInfo.srv"
  "srv/GetDriverInfo.srv"
  "action/ExecuteGlance.action"
  "action/IdentifyObject.action"
  "action/TrainHam.action"
  "action/RefineHam.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs action_msgs diagnostic_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
