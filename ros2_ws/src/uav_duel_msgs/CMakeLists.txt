cmake_minimum_required(VERSION 3.8)
project(uav_duel_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/UavState.msg"
  "msg/ArenaState.msg"
  "msg/UavAction.msg"
  "msg/TransitionBatch.msg"
  "msg/TensorInfo.msg"
  "msg/ActorWeights.msg"
  "msg/Exploration.msg"
  "msg/EpisodeResult.msg"
  "msg/TrainingStatus.msg"
  "msg/NodeStatus.msg"
  "msg/ArenaStateBatch.msg"
  "msg/ActionBatch.msg"
  "msg/RolloutBatch.msg"
  "msg/EpisodeResultBatch.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
