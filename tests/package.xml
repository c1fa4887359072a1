<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tests</name>
  <version>0.1.0</version>
  <description>Integration tests: the project against independent reference implementations (Python peers) and end-to-end runs.</description>
  <maintainer email="acrobot@example.org">Acrobot project</maintainer>
  <license>Apache-2.0</license>
  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
