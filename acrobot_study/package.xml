<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acrobot_study</name>
  <version>0.1.0</version>
  <description>The Acrobot study: scenarios, the one success definition, the batch runner, the robustness protocol, the report.</description>
  <maintainer email="acrobot@example.org">Acrobot project</maintainer>
  <license>Apache-2.0</license>
  <depend>acrobot_sim</depend>
  <depend>acrobot_control</depend>
  <depend>acrobot_rl</depend>
  <depend>acrobot_viz</depend>
  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
