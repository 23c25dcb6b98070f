# The robot's graph: the three drivers (imu_node, encoder_node, qik_node),
# kalman_node, lqr_node and robot_state_publisher, each its own process;
# optionally the recorder and the Foxglove live view.
#
#   ros2 launch balbot_bringup robot.launch.yaml
#   ros2 service call /enable std_srvs/srv/SetBool "{data: true}"    # arm, once held upright
#
# lqr_node starts disarmed: zero torque until `enable`, so nothing spins
# while the robot lies on the bench. Hold the robot still while kalman_node
# calibrates the gyro (100 samples, 0.5 s). The wiring (ports, I2C bus and
# address, signs) is in the robot file, config/balbot.yaml.
#
# emulate:=true runs the same graph off the robot: emulator_node (balbot_sim)
# serves an emulated robot's Qik, encoder board and MPU-6050 in
# emulator_dir, and the three drivers open those instead of the robot's
# devices; everything else is unchanged, the robot file included. The
# emulated robot starts held, as the twin does:
#
#   ./balbot launch robot.launch.yaml emulate:=true       (pip path)
#   ./balbot op enable && ./balbot op release
#
# robot_state_publisher and joint_state_publisher have no pip wheel: on the
# pip path the runner leaves them out, saying so in one line (no TF then).
#
# Only what the pip path's runner (balbot_bringup.launch_runner) reads is
# used here, as in twin.launch.yaml.
launch:
- arg:
    name: params_file
    default: $(find-pkg-share balbot_bringup)/config/balbot.yaml
    description: the robot file every node reads (parameter_set, wiring, per-node tuning)
- arg:
    name: namespace
    default: ''
    description: ROS namespace of every node (empty is the root)
- arg:
    name: controller
    default: lqr
    description: the balance controller, lqr (lqr_node) or mpc (mpc_node, which plans within the battery's voltage)
- arg:
    name: record
    default: 'false'
    description: record the balbot topics with recorder_node (true/false)
- arg:
    name: output
    # ros2 launch refuses a parameter that is empty after substitution; the
    # YAML text '' is the empty string, which recorder_node reads as "make a name".
    default: "''"
    description: bag directory for record:=true ('' is balbot_<date>-<time> in the working directory)
- arg:
    name: viz
    default: 'false'
    description: serve the running graph to the Foxglove app with viz_node (true/false)
- arg:
    name: viz_port
    default: '8765'
    description: viz_node's WebSocket port (Foxglove's default)
- arg:
    name: viz_host
    default: 0.0.0.0
    description: viz_node's listening address (every interface, so that a laptop reaches the robot)
- arg:
    name: emulate
    default: 'false'
    description: run the graph against an emulated robot (emulator_node) instead of the robot's devices (true/false)
- arg:
    name: emulator_dir
    default: /tmp/balbot_emulator
    description: with emulate:=true, where the emulated devices appear (two ptys and an I2C socket)
- arg:
    name: emulator_parameter_set
    default: "''"
    description: with emulate:=true, the parameter set the emulated robot is ('' is the robot file's parameter_set)
- arg:
    name: initial_tilt
    default: '0.08726646259971647'
    description: with emulate:=true, the tilt the emulated robot is held at [rad], a float (default 5 deg)
- arg:
    name: push_force
    default: '0.15'
    description: with emulate:=true, the force of a sim/push [N], a float (the A.2 disturbance)
- arg:
    name: push_duration
    default: '0.1'
    description: with emulate:=true, the length of a sim/push [s], a float

# First, so that it is subscribed before the first sample flows.
- node:
    pkg: balbot_analysis
    exec: recorder_node
    name: recorder
    namespace: $(var namespace)
    if: $(var record)
    param:
    - from: $(var params_file)
    - name: output
      value: $(var output)

# The drivers, each twice: on the robot's devices, or (emulate:=true) on the emulator's.
- node:
    pkg: balbot_driver
    exec: imu_node
    name: imu_node
    namespace: $(var namespace)
    unless: $(var emulate)
    param:
    - from: $(var params_file)
- node:
    pkg: balbot_driver
    exec: imu_node
    name: imu_node
    namespace: $(var namespace)
    if: $(var emulate)
    param:
    - from: $(var params_file)
    - name: bus_socket
      value: $(var emulator_dir)/i2c.sock

- node:
    pkg: balbot_driver
    exec: encoder_node
    name: encoder_node
    namespace: $(var namespace)
    unless: $(var emulate)
    param:
    - from: $(var params_file)
- node:
    pkg: balbot_driver
    exec: encoder_node
    name: encoder_node
    namespace: $(var namespace)
    if: $(var emulate)
    param:
    - from: $(var params_file)
    - name: port
      value: $(var emulator_dir)/encoders

# Brakes until wheel_torque arrives.
- node:
    pkg: balbot_driver
    exec: qik_node
    name: qik_node
    namespace: $(var namespace)
    unless: $(var emulate)
    param:
    - from: $(var params_file)
    - name: controller_node  # the one wheel_torque writer it takes (balbot_node.command_sources)
      value: $(var controller)_node
- node:
    pkg: balbot_driver
    exec: qik_node
    name: qik_node
    namespace: $(var namespace)
    if: $(var emulate)
    param:
    - from: $(var params_file)
    - name: port
      value: $(var emulator_dir)/qik
    - name: controller_node
      value: $(var controller)_node

- node:
    pkg: balbot_estimator
    exec: kalman_node
    name: kalman_node
    namespace: $(var namespace)
    param:
    - from: $(var params_file)

- node:
    pkg: balbot_controller
    exec: $(var controller)_node
    name: $(var controller)_node
    namespace: $(var namespace)
    param:
    - from: $(var params_file)

# The emulated robot, held until sim/release. Last of the loop, as sim_node in twin.launch.yaml: the
# drivers retry until its devices exist, and the runner stops it first, so that the robot is caught
# before its controller stops (with lqr_node gone first, it would fall at every stop).
- node:
    pkg: balbot_sim
    exec: emulator_node
    name: emulator_node
    namespace: $(var namespace)
    if: $(var emulate)
    param:
    - from: $(var params_file)
    - name: emulated_parameter_set
      value: $(var emulator_parameter_set)
    - name: initial_state
      value: '[0.0, $(var initial_tilt), 0.0, 0.0]'
    - name: push_force
      value: $(var push_force)
    - name: push_duration
      value: $(var push_duration)
    - name: qik_port
      value: $(var emulator_dir)/qik
    - name: encoder_port
      value: $(var emulator_dir)/encoders
    - name: i2c_socket
      value: $(var emulator_dir)/i2c.sock

# The TF tree needs every joint of the URDF: the wheels (psi, joint_states from
# encoder_node) and the body's pitch (theta, in the estimator's state). The
# joint_state_publisher merges the two into robot_joint_states: it reads
# wheel_joint_states (remapped to the encoder's joint_states) and state, and its
# own joint_states output is remapped so it never feeds back into the loop.
- node:
    pkg: joint_state_publisher
    exec: joint_state_publisher
    name: joint_state_publisher
    namespace: $(var namespace)
    param:
    - from: $(find-pkg-share balbot_bringup)/config/robot_description.yaml
    - name: source_list
      value: [wheel_joint_states, state]
    remap:
    - from: wheel_joint_states
      to: joint_states
    - from: joint_states
      to: robot_joint_states

# The URDF (generated from the parameter set) as its robot_description
# parameter; it turns robot_joint_states into the TF of body, wheels and IMU.
- node:
    pkg: robot_state_publisher
    exec: robot_state_publisher
    name: robot_state_publisher
    namespace: $(var namespace)
    param:
    - from: $(find-pkg-share balbot_bringup)/config/robot_description.yaml
    remap:
    - from: joint_states
      to: robot_joint_states

- node:
    pkg: balbot_analysis
    exec: viz_node
    name: viz_node
    namespace: $(var namespace)
    if: $(var viz)
    param:
    - from: $(var params_file)
    - name: port
      value: $(var viz_port)
    - name: host
      value: $(var viz_host)
