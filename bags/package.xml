<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bags</name>
  <version>0.1.0</version>
  <description>MCAP (rosbag2 profile) recording, reading, run metrics, comparison figures and the study report.</description>
  <maintainer email="acrobot@example.org">Acrobot project</maintainer>
  <license>Apache-2.0</license>
  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
