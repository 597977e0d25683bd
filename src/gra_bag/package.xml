<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gra_bag</name>
  <version>0.1.0</version>
  <description>The gra-sil MCAP writer and reader in the rosbag2 layout (the mcap Python libraries come from pip).</description>
  <maintainer email="gra-sil@example.invalid">gra-sil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>gra_contract</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
