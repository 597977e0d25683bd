<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gra_controller</name>
  <version>0.1.0</version>
  <description>The reference model, the adaptive fault-tolerant controller, static output feedback and open loop of the gra-sil bench, and their ROS 2 node.</description>
  <maintainer email="gra-sil@example.invalid">gra-sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gra_contract</exec_depend>
  <exec_depend>gra_design</exec_depend>
  <exec_depend>gra_ros</exec_depend>
  <exec_depend>gra_bag</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
