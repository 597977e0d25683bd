<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gra_recorder</name>
  <version>0.1.0</version>
  <description>The gra-sil recorder node: every topic of a run into one MCAP bag that ros2 bag, rosbags and Foxglove open.</description>
  <maintainer email="gra-sil@example.invalid">gra-sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gra_contract</exec_depend>
  <exec_depend>gra_design</exec_depend>
  <exec_depend>gra_ros</exec_depend>
  <exec_depend>gra_bag</exec_depend>
  <exec_depend>gra_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
