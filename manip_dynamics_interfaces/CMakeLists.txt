cmake_minimum_required(VERSION 3.8)
project(manip_dynamics_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Jacobian.msg"
  "msg/ModelInfo.msg"
  "srv/TransformDifferentialMotion.srv"
  "srv/ComputeJacobian.srv"
  "srv/TwistToJointVelocities.srv"
  "srv/InverseDynamics.srv"
  "srv/SetPayload.srv"
  "srv/CheckTrajectory.srv"
  "srv/ComputeDynamics.srv"
  "srv/GetModel.srv"
  "srv/RetimeTrajectory.srv"
  "srv/IdentifyPayload.srv"
  DEPENDENCIES std_msgs geometry_msgs sensor_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
