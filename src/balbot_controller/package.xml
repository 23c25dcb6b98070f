<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>balbot_controller</name>
  <version>0.1.0</version>
  <description>LQR design (python-control) and the event-driven balance controller node.</description>
  <maintainer email="maintainers@balbot.dev">balbot maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend version_gte="7.1.4">rclpy</exec_depend>  <!-- rclpy.experimental.EventsExecutor -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>balbot_model</exec_depend>
  <exec_depend>balbot_node</exec_depend>
  <exec_depend>python-control-pip</exec_depend>
  <exec_depend>casadi-pip</exec_depend>            <!-- physical_limit: optimal control (no python3-casadi key; pip casadi==3.7.2) -->
  <!-- mpc_node's QP solver daqp has no rosdep key: pip install daqp==0.11.0 (docs/robot.md) -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>          <!-- robustness: the tolerances and the robot file -->
  <exec_depend>python3-dask</exec_depend>         <!-- robustness: the Monte-Carlo study on a cluster -->
  <exec_depend>python3-distributed</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
