<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>balbot_sim</name>
  <version>0.1.0</version>
  <description>Simulated twin: integrates the nonlinear equations of motion and publishes the same sensor topics as the robot; and the emulated robot, the same physics behind the robot's own devices.</description>
  <maintainer email="maintainers@balbot.dev">balbot maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend version_gte="7.1.4">rclpy</exec_depend>  <!-- rclpy.experimental.EventsExecutor -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>balbot_model</exec_depend>
  <exec_depend>balbot_node</exec_depend>
  <exec_depend>balbot_driver</exec_depend>  <!-- emulator_node: the device emulators and protocols -->
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
