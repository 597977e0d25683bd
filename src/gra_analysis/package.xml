<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gra_analysis</name>
  <version>0.1.0</version>
  <description>Replay of gra-sil bags: the paper's Section 5 metrics and claims, figures, reports, and bag playback.</description>
  <maintainer email="gra-sil@example.invalid">gra-sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gra_contract</exec_depend>
  <exec_depend>gra_design</exec_depend>
  <exec_depend>gra_bag</exec_depend>
  <exec_depend>gra_foxglove</exec_depend>
  <exec_depend>gra_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
