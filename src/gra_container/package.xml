<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gra_container</name>
  <version>0.1.0</version>
  <description>One process holding the plant, fault, observer and controller nodes of the gra-sil bench (gra-sil run --compose).</description>
  <maintainer email="gra-sil@example.invalid">gra-sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gra_plant</exec_depend>
  <exec_depend>gra_faults</exec_depend>
  <exec_depend>gra_observer</exec_depend>
  <exec_depend>gra_controller</exec_depend>
  <exec_depend>gra_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
