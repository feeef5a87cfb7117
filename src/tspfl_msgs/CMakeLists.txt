cmake_minimum_required(VERSION 3.8)
project(tspfl_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

# Every interface of the package; tests import each one found in msg/, srv/ and action/.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TaskSpacePoint.msg"
  "msg/TaskSpaceTrajectory.msg"
  "msg/PlannerStatistics.msg"
  "msg/PlanVerification.msg"
  "msg/SwingUpPlan.msg"
  "msg/ControllerState.msg"
  "msg/SimulatorStatus.msg"
  "srv/PlanSwingUp.srv"
  "srv/ResetSimulation.srv"
  "srv/ApplyPush.srv"
  "action/PlanSwingUp.action"
  DEPENDENCIES builtin_interfaces std_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
