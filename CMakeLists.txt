# One package for the interfaces in msg/ and the Python code: rosidl generates the Python
# package `sfda_ros` (sfda_ros.msg), and our sources are merged into it (a second
# ament_python_install_package of the same name would collide with the generated target).
cmake_minimum_required(VERSION 3.16)
project(sfda_ros C CXX)

# A virtual environment inside the source tree (the repository's .venv) puts numpy's headers
# "in the source directory", which CMake refuses in an exported target's include path (the
# generated Python typesupport exports it): reach them through a link outside the tree.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
execute_process(COMMAND "${Python3_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
                OUTPUT_VARIABLE _numpy_include OUTPUT_STRIP_TRAILING_WHITESPACE)
string(FIND "${_numpy_include}" "${CMAKE_SOURCE_DIR}/" _numpy_in_source)
if(_numpy_in_source EQUAL 0)
  string(MD5 _numpy_key "${_numpy_include}")
  set(_numpy_link "/tmp/sfda_ros-numpy-include-${_numpy_key}")
  file(CREATE_LINK "${_numpy_include}" "${_numpy_link}" SYMBOLIC)
  set(Python3_NumPy_INCLUDE_DIR "${_numpy_link}" CACHE PATH "numpy headers" FORCE)
endif()

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AgentEpisode.msg"
  "msg/EpisodeSummary.msg"
  "msg/RobotStatus.msg"
  "msg/FleetStatus.msg"
  "msg/DecisionRequest.msg"
  DEPENDENCIES builtin_interfaces
)

# The Python code, merged into the generated package.
install(DIRECTORY sfda_ros/ DESTINATION "${PYTHON_INSTALL_DIR}/${PROJECT_NAME}"
        PATTERN "__pycache__" EXCLUDE PATTERN "*.pyc" EXCLUDE)
install(DIRECTORY config launch models rviz DESTINATION share/${PROJECT_NAME})

# Executables where `ros2 run` looks (lib/<package>): thin wrappers of sfda_ros.launcher, the
# same names as its EXECUTABLES (test/test_launcher.py checks the two lists agree).
set(SFDA_EXECUTABLES sim manager policy dc fleet_bridge standin_robot standin_tasks viz record replay bringup train imitate
    evaluate compare baselines reproduce)
foreach(exe ${SFDA_EXECUTABLES})
  file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/bin/${exe}"
       "#!/usr/bin/env python3\nimport sys\n\nfrom sfda_ros.launcher import run\n\n"
       "sys.exit(run('${exe}'))\n")
  install(PROGRAMS "${CMAKE_CURRENT_BINARY_DIR}/bin/${exe}" DESTINATION lib/${PROJECT_NAME})
endforeach()

ament_package()
