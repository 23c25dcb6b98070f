<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>balbot_node</name>
  <version>0.1.0</version>
  <description>What the balbot nodes and the programs that talk to them share over rclpy: the readiness contract of the loop, a graph client for service calls and parameters, real-time scheduling, and the operator command.</description>
  <maintainer email="maintainers@balbot.dev">balbot maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend version_gte="7.1.4">rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>balbot_model</exec_depend>
  <!-- rosbags has no rosdep key: pip install rosbags==0.11.9 (docs/robot.md, "On the robot: native ROS 2"); cdr_input decodes kalman_node's IMU input with it. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
