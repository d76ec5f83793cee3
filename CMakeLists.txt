cmake_minimum_required(VERSION 3.0.2)
project(smach_recovery)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  actionlib_msgs
  geometry_msgs
  sensor_msgs
  std_msgs
  std_srvs
)

catkin_python_setup()

add_message_files(FILES
  EndpointState.msg
  StaticData.msg
  TaxelArray.msg
  Dynamic.msg
  DynamicData.msg
  GripperState.msg
  SkillTag.msg
  AnomalySignal.msg
)

add_service_files(FILES
  GripperCommand.srv
  GetJson.srv
  AnomalyClassification.srv
  InjectAnomaly.srv
)

add_action_files(FILES
  FollowCartesianTrajectory.action
)

generate_messages(DEPENDENCIES actionlib_msgs geometry_msgs sensor_msgs std_msgs)

catkin_package(CATKIN_DEPENDS message_runtime actionlib_msgs geometry_msgs sensor_msgs std_msgs)

file(GLOB SMACH_RECOVERY_SCRIPTS ${PROJECT_SOURCE_DIR}/scripts/* ${PROJECT_SOURCE_DIR}/test/ros/*.py)
catkin_install_python(PROGRAMS ${SMACH_RECOVERY_SCRIPTS}
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

install(DIRECTORY launch config DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB SMACH_RECOVERY_ROSTESTS ${PROJECT_SOURCE_DIR}/test/ros/*.test)
  foreach(T ${SMACH_RECOVERY_ROSTESTS})
    add_rostest(${T})
  endforeach()
endif()
