cmake_minimum_required(VERSION 3.8)
project(gra_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/FaultEvent.msg"
  "msg/FaultState.msg"
  "srv/InjectFault.srv"
  "srv/FaultStatus.srv"
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
