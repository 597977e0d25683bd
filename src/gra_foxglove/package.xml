<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gra_foxglove</name>
  <version>0.1.0</version>
  <description>The gra-sil live view: a Foxglove WebSocket server (foxglove-sdk, from PyPI) of a running graph or a recorded bag, and the bridge node that feeds it the CDR bytes as published.</description>
  <maintainer email="gra-sil@example.invalid">gra-sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gra_contract</exec_depend>
  <exec_depend>gra_bag</exec_depend>
  <exec_depend>gra_ros</exec_depend>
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
