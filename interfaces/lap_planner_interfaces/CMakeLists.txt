cmake_minimum_required(VERSION 3.15)
project(lap_planner_interfaces)

# Built two ways: by colcon on a ROS 2 Jazzy install (an ordinary ament_cmake package), or by
# `pip install` (scikit-build-core, SKBUILD set) from the PyPI ROS wheels, which install a ROS
# tree into a Python prefix. The block below handles what those wheels leave undone.
if(SKBUILD)
  # In pip's isolated build environment the ROS tree of the build requirements lies under
  # the prefixes of sys.path (<prefix>/lib/pythonX.Y/site-packages); ament_index finds
  # packages only through AMENT_PREFIX_PATH and find_package only through CMAKE_PREFIX_PATH.
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c [=[
import os, sys
found = []
for entry in sys.path:
    d = os.path.abspath(entry or '.')
    for _ in range(4):
        d = os.path.dirname(d)
        if os.path.isdir(os.path.join(d, 'share', 'ament_cmake_core')):
            if d not in found:
                found.append(d)
            break
print(';'.join(found), end='')
]=]
    OUTPUT_VARIABLE _ros_prefixes
    RESULT_VARIABLE _ros_prefixes_status)
  if(NOT _ros_prefixes_status EQUAL 0 OR _ros_prefixes STREQUAL "")
    message(FATAL_ERROR "no ROS tree (share/ament_cmake_core) under the build "
      "environment's sys.path: are the ros-jazzy-* build requirements installed?")
  endif()
  message(STATUS "ROS prefixes of the build environment: ${_ros_prefixes}")
  list(PREPEND CMAKE_PREFIX_PATH ${_ros_prefixes})
  if(DEFINED ENV{AMENT_PREFIX_PATH} AND NOT "$ENV{AMENT_PREFIX_PATH}" STREQUAL "")
    string(REPLACE ";" ":" _ament_prefixes "${_ros_prefixes}")
    set(ENV{AMENT_PREFIX_PATH} "${_ament_prefixes}:$ENV{AMENT_PREFIX_PATH}")
  else()
    string(REPLACE ";" ":" _ament_prefixes "${_ros_prefixes}")
    set(ENV{AMENT_PREFIX_PATH} "${_ament_prefixes}")
  endif()
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(nav_msgs REQUIRED)

# The message packages' exported *__rosidl_generator_py targets name the Python and NumPy
# include directories of the machine that built them; a wheel's are not on this machine
# (CMake: "Imported target ... includes non-existent path"). Point the missing ones at this
# interpreter's. On a ROS install the paths exist and nothing changes.
if(NOT CMAKE_VERSION VERSION_LESS 3.21)
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
  get_directory_property(_imported IMPORTED_TARGETS)
  foreach(_target IN LISTS _imported)
    if(NOT _target MATCHES "__rosidl_generator_py$")
      continue()
    endif()
    get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _includes)
      continue()
    endif()
    set(_repaired)
    set(_changed FALSE)
    foreach(_dir IN LISTS _includes)
      if(EXISTS "${_dir}")
        list(APPEND _repaired "${_dir}")
      else()
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      list(APPEND _repaired ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      list(REMOVE_DUPLICATES _repaired)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_repaired}")
    endif()
  endforeach()
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/PlanProgram.action"
  "srv/Execute.srv"
  DEPENDENCIES action_msgs builtin_interfaces nav_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
