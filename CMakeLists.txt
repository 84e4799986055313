# One ament_cmake package holding both the ROS 2 interfaces (msg/) and the
# Python code (turbswim_ros/), the usual layout for a Python package with its
# own messages. Builds with `colcon build` on a full ROS 2 install and in a
# virtual environment of ROS 2 Kilted PyPI wheels (see README.md).
cmake_minimum_required(VERSION 3.16)
project(turbswim_ros NONE)
enable_language(C CXX)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# Interfaces: every msg/*.msg file (sorted, so the generated code is stable).
file(GLOB _msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
list(SORT _msg_files)
rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  DEPENDENCIES std_msgs geometry_msgs
)

# The Python package, beside the generated turbswim_ros.msg module.
# (ament_python_install_package() after rosidl_generate_interfaces() fails in
# Kilted with a duplicate target, ros2/rosidl_python#141, so install it as a
# directory instead. No FILES_MATCHING: with it, `colcon build --symlink-install`
# falls back to copying, and edited modules would need a rebuild.)
ament_get_python_install_dir(_python_install_dir)
install(DIRECTORY ${PROJECT_NAME}/
  DESTINATION "${_python_install_dir}/${PROJECT_NAME}"
  PATTERN "__pycache__" EXCLUDE
  PATTERN "*.pyc" EXCLUDE
)

# Executables: one small script per executable in scripts/, installed where
# `ros2 run turbswim_ros <executable>` looks for them.
file(GLOB _executables CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/scripts/*")
if(_executables)
  install(PROGRAMS ${_executables} DESTINATION lib/${PROJECT_NAME})
endif()

# Run files (YAML parameter files, launch files), where ROS 2 tools look for them.
foreach(_dir config launch)
  if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${_dir}")
    install(DIRECTORY ${_dir}/ DESTINATION share/${PROJECT_NAME}/${_dir})
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
