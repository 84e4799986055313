<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>turbswim_ros</name>
  <version>0.1.0</version>
  <description>
    Smart microswimmers that learn to navigate 2D and 3D turbulence with
    multi-swimmer adversarial Q-learning, as ROS 2 nodes and interfaces.
    Reproduces Alageshan, Verma, Bec and Pandit, "Machine learning strategies
    for path-planning microswimmers in turbulent flows", Phys. Rev. E 101,
    043110 (2020).
  </description>
  <maintainer email="maintainers@turbswim-ros.example.org">turbswim_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
