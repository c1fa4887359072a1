cmake_minimum_required(VERSION 3.8)
project(acrobot_msgs)

# The ROS 2 (rosidl) side of this directory. The Rust crate (Cargo.toml, src/, build.rs) sits
# beside it and embeds the same msg/*.msg files; colcon builds only this CMake package.

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ControllerStatus.msg"
  "msg/HybridStatus.msg"
  "msg/SimulatorStatus.msg"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
