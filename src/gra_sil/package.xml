<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gra_sil</name>
  <version>0.1.0</version>
  <description>The gra-sil command line: the bringup that starts every node as its own process, runs a scenario and records it, the monolithic loop, sweeps and reproduce.</description>
  <maintainer email="gra-sil@example.invalid">gra-sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gra_contract</exec_depend>
  <exec_depend>gra_design</exec_depend>
  <exec_depend>gra_ros</exec_depend>
  <exec_depend>gra_bag</exec_depend>
  <exec_depend>gra_foxglove</exec_depend>
  <exec_depend>gra_plant</exec_depend>
  <exec_depend>gra_faults</exec_depend>
  <exec_depend>gra_observer</exec_depend>
  <exec_depend>gra_controller</exec_depend>
  <exec_depend>gra_recorder</exec_depend>
  <exec_depend>gra_analysis</exec_depend>
  <exec_depend>gra_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
