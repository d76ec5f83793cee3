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
  RecoveryDecision.srv
  RecoveryOutcome.srv
  RecoveryAnswer.srv
  OperatorAnswer.srv
)

add_action_files(FILES
  FollowCartesianTrajectory.action
)

generate_messages(DEPENDENCIES actionlib_msgs geometry_msgs sensor_msgs std_msgs)

catkin_package(CATKIN_DEPENDS message_runtime actionlib_msgs geometry_msgs sensor_msgs std_msgs)

# The nodes.  msg/srv/action files and their generated Python are installed by generate_messages();
# the Python package by catkin_python_setup() (setup.py).
file(GLOB SMACH_RECOVERY_SCRIPTS ${PROJECT_SOURCE_DIR}/scripts/*)
catkin_install_python(PROGRAMS ${SMACH_RECOVERY_SCRIPTS}
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

# What the launch files and nodes read at run time (config/*.yaml: default ~config of the nodes,
# smach_recovery.config.default_config_path).  In a workspace whose package parts are symlinks
# (tools/setup.sh) CMake would install the symlinks themselves, leaving the install space pointing
# back into the source tree: resolve them and copy the directories' contents.
foreach(D launch config)
  get_filename_component(SMACH_RECOVERY_DIR ${PROJECT_SOURCE_DIR}/${D} REALPATH)
  install(DIRECTORY ${SMACH_RECOVERY_DIR}/ DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/${D})
endforeach()

if(CATKIN_ENABLE_TESTING)
  # the rostest client nodes (devel-space wrappers for `rostest smach_recovery x.test`)
  file(GLOB SMACH_RECOVERY_TEST_NODES ${PROJECT_SOURCE_DIR}/test/ros/*.py)
  catkin_install_python(PROGRAMS ${SMACH_RECOVERY_TEST_NODES}
    DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
  find_package(rostest REQUIRED)
  file(GLOB SMACH_RECOVERY_ROSTESTS ${PROJECT_SOURCE_DIR}/test/ros/*.test)
  foreach(T ${SMACH_RECOVERY_ROSTESTS})
    add_rostest(${T})
  endforeach()
endif()
