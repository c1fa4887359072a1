<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acrobot_control</name>
  <version>0.1.0</version>
  <description>Model-based Acrobot control: equilibrium, linearization, LQR (CARE), swing-up OCP (SQP on Clarabel), LTV-MPC tracking and the hybrid switcher.</description>
  <maintainer email="acrobot@example.org">Acrobot project</maintainer>
  <license>Apache-2.0</license>
  <depend>acrobot_sim</depend>
  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
