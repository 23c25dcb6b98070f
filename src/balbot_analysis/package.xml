<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>balbot_analysis</name>
  <version>0.1.0</version>
  <description>rosbag2 recording, paper-style analysis and plots, and sensor calibration for balbot.</description>
  <maintainer email="maintainers@balbot.dev">balbot maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>balbot_model</exec_depend>
  <exec_depend>balbot_node</exec_depend>
  <exec_depend>urdfdom_py</exec_depend>  <!-- urdf_parser_py: viz_node reads the shapes from the URDF -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-imageio</exec_depend>  <!-- the animation of analyze; MP4 needs its ffmpeg plugin -->
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags has no rosdep key: pip install rosbags==0.11.9 (docs/robot.md, "On the robot: native ROS 2"). -->
  <!-- viz_node: foxglove-sdk has no rosdep key either: pip install foxglove-sdk==0.30.3. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
