# The twin's graph: sim_node in the drivers' place, kalman_node and lqr_node,
# and optionally the recorder and the Foxglove live view. Each node is its
# own process, as on the robot.
#
#   ros2 launch balbot_bringup twin.launch.yaml record:=true output:=out/run1
#   ./balbot launch twin.launch.yaml record:=true output:=out/run1      (pip path)
#
# The twin starts held at initial_tilt, as a hand holds the robot, and
# lqr_node arms at once (autostart): safe while the twin is held. Let go
# once `./balbot op status` says the loop is ready: `./balbot op release`
# (`ros2 service call /sim/release std_srvs/srv/Trigger`). `./balbot twin`
# does the same by the readiness contract, then pushes and analyses.
#
# Only what the pip path's runner (balbot_bringup.launch_runner) reads is
# used here: launch, arg, let, node with pkg/exec/name/namespace/param/
# remap/if/unless, $(var NAME) and $(find-pkg-share PKG). It refuses
# anything else, so that both paths start the same graph.
#
# Argument values are strings, as ros2 launch passes them; a parameter
# value that is a string is read as YAML after substitution (ros2 launch's
# rule), so "0.15" reaches the node as a double.
launch:
- arg:
    name: params_file
    default: $(find-pkg-share balbot_bringup)/config/balbot.yaml
    description: the robot file every node reads (parameter_set, per-node tuning)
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
    default: 127.0.0.1
    description: viz_node's listening address (0.0.0.0 to reach it from another machine)
- arg:
    name: initial_tilt
    default: '0.08726646259971647'
    description: tilt the twin is held at [rad], a float (default 5 deg)
- arg:
    name: push_force
    default: '0.15'
    description: force of a sim/push [N], a float (the A.2 disturbance)
- arg:
    name: push_duration
    default: '0.1'
    description: length of a sim/push [s], a float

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
    - name: autostart
      value: true

# Held until sim/release (hold_time < 0, sim_node's default).
- node:
    pkg: balbot_sim
    exec: sim_node
    name: sim_node
    namespace: $(var namespace)
    param:
    - from: $(var params_file)
    - name: initial_state
      value: '[0.0, $(var initial_tilt), 0.0, 0.0]'
    - name: push_force
      value: $(var push_force)
    - name: push_duration
      value: $(var push_duration)
    - name: controller_node  # the one wheel_torque writer it takes (balbot_node.command_sources)
      value: $(var controller)_node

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
