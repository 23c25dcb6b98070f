"""The names the nodes agree on over DDS (docs/interfaces.md); plain data, no rclpy.

``joint_states`` and ``wheel_torque`` are sensor_msgs/JointState with one
entry per wheel, :data:`WHEEL_JOINTS`, matched by name (the order in a
message is free). ``state`` and ``sim/state`` are JointState too, with the
two generalized coordinates :data:`STATE_JOINTS`: position [φ, θ] [rad],
velocity [φ̇, θ̇] [rad/s] (:mod:`balbot_model.dynamics` for the signs).

Diagnostics: every node publishes one DiagnosticStatus on ``diagnostics``
whose ``hardware_id`` is one of the ``HARDWARE_*`` ids below; the keys that
another program reads back (the readiness contract,
:mod:`balbot_node.readiness`) are named here as ``KEY_*``.

QoS, as plain data (:mod:`balbot_node.qos` makes rclpy profiles of them):
the sensor and command topics use :data:`QOS_SENSOR_DATA` (rclpy's
``qos_profile_sensor_data``: best effort, keep last 5, volatile), because a
late sample is worth less than the next one. The loop's readers, the
estimator (``imu/data_raw``, ``joint_states``) and the controller
(``state``), use :data:`QOS_SENSOR_STREAM`, the same but keep last
:data:`STREAM_DEPTH`: the filter integrates every sample and the controller
answers every state, so a short stall of their process must not drop any (at
1 kHz five samples are 5 ms, and a loaded two-core machine stalls a process
longer than that). The command sinks keep depth 5: only the newest torque
matters to a motor. Depth is not part of QoS matching, so every reader
matches the same publishers. ``diagnostics`` uses
:data:`QOS_DIAGNOSTICS` (reliable, keep last 10), because a reader must not
miss a fault report.
"""

__all__ = [
    'NODE_NAMES',
    'WHEEL_JOINTS', 'STATE_JOINTS',
    'TOPIC_IMU_RAW', 'TOPIC_JOINT_STATES', 'TOPIC_STATE', 'TOPIC_IMU_FILTERED', 'TOPIC_WHEEL_TORQUE',
    'TOPIC_SIM_STATE', 'TOPIC_DIAGNOSTICS', 'TOPIC_EXCITATION', 'TOPIC_MOTOR_VOLTAGE',
    'SERVICE_ENABLE', 'SERVICE_EXCITE', 'SERVICE_ESTIMATOR_RESET', 'SERVICE_SIM_RESET', 'SERVICE_SIM_RELEASE',
    'SERVICE_SIM_PUSH',
    'HARDWARE_SIM', 'HARDWARE_ESTIMATOR', 'HARDWARE_CONTROLLER', 'HARDWARE_DRIVE', 'HARDWARE_RECORDER',
    'KEY_CALIBRATING', 'KEY_ARMED', 'KEY_FALLEN', 'KEY_HELD', 'KEY_ANSWERED_COMMANDS', 'KEY_REALTIME',
    'KEY_LATENCY_P50', 'KEY_LATENCY_P99', 'KEY_LATENCY_MAX', 'KEY_LATENCY_SAMPLES', 'KEY_PUBLISH_STALLS',
    'KEY_LONGEST_PUBLISH', 'KEY_RECORDED_MESSAGES',
    'QOS_SENSOR_DATA', 'QOS_SENSOR_STREAM', 'STREAM_DEPTH', 'QOS_DIAGNOSTICS',
    'joint_values', 'stamp_ns',
]

#: Every balbot node's own name (what it gives ``Node.__init__``), as the robot file's ``/**/<node>`` sections
#: name them; a section naming none of these reaches no balbot node (:mod:`balbot_node.params_files`).
NODE_NAMES = ('sim_node', 'emulator_node', 'kalman_node', 'lqr_node', 'mpc_node', 'recorder', 'imu_node',
              'encoder_node', 'qik_node', 'viz_node')

WHEEL_JOINTS = ('left_wheel_joint', 'right_wheel_joint')
STATE_JOINTS = ('wheel', 'pitch')

TOPIC_IMU_RAW = 'imu/data_raw'
TOPIC_JOINT_STATES = 'joint_states'
TOPIC_STATE = 'state'
TOPIC_IMU_FILTERED = 'imu/data'
TOPIC_WHEEL_TORQUE = 'wheel_torque'
TOPIC_SIM_STATE = 'sim/state'
TOPIC_DIAGNOSTICS = 'diagnostics'
# For identification (balbot_analysis.identify): what lqr_node added to each wheel's torque during an experiment
# [N·m], stamped as the torque it went into; what qik_node wrote to the motors, each wheel's terminal voltage in
# its forward sense [V], stamped at the write. Both JointState with WHEEL_JOINTS' efforts.
TOPIC_EXCITATION = 'excitation'
TOPIC_MOTOR_VOLTAGE = 'motor_voltage'

SERVICE_ENABLE = 'enable'  # std_srvs/SetBool, lqr_node
SERVICE_EXCITE = 'excite'  # std_srvs/Trigger, lqr_node: start an identification experiment (armed only)
SERVICE_ESTIMATOR_RESET = 'reset'  # std_srvs/Trigger, kalman_node
SERVICE_SIM_RESET = 'sim/reset'  # std_srvs/Trigger, sim_node
SERVICE_SIM_RELEASE = 'sim/release'
SERVICE_SIM_PUSH = 'sim/push'

HARDWARE_SIM = 'balbot_sim'  # the simulated robot: sim_node (the twin) or emulator_node (the emulated robot)
HARDWARE_ESTIMATOR = 'balbot_estimator'
HARDWARE_CONTROLLER = 'balbot_controller'
HARDWARE_DRIVE = 'balbot_drive'  # qik_node, the motor driver
HARDWARE_RECORDER = 'bag'

KEY_CALIBRATING = 'calibrating'  # estimator: True while it averages the gyro offset
KEY_ARMED = 'armed'  # controller
KEY_FALLEN = 'fallen'  # controller (latched) and twin (on the ground)
KEY_HELD = 'held'  # twin: held by the "hand" until sim/release
# The wheels' node: commands it applied that answer a sample of the loop (sim_node: stamped with one of its own
# samples; qik_node: with one of the estimator's states, and sent to the Qik)
KEY_ANSWERED_COMMANDS = 'commands_answering_samples'
KEY_REALTIME = 'realtime'  # loop nodes: the scheduling they got
# controller: sensor stamp → torque since start or enable; qik_node: → its serial write, since start [s]
KEY_LATENCY_P50 = 'latency_p50'
KEY_LATENCY_P99 = 'latency_p99'
KEY_LATENCY_MAX = 'latency_max'
KEY_LATENCY_SAMPLES = 'latency_samples'
KEY_PUBLISH_STALLS = 'publish_stalls'  # controller: torque publishes that took longer than one period
KEY_LONGEST_PUBLISH = 'longest_publish'  # controller: the longest of those [s]
KEY_RECORDED_MESSAGES = 'messages'  # recorder: 'messages<topic>' is that topic's count, there once it records it

QOS_SENSOR_DATA = {'reliability': 'best_effort', 'history': 'keep_last', 'depth': 5, 'durability': 'volatile'}
# 50 ms at 1 kHz, the controller's whole bridge (hold 20 ms + ramp 30 ms): a reader stalled longer has lost the
# loop anyway; 250 ms at 200 Hz, the estimator's max_sample_gap.
STREAM_DEPTH = 50
QOS_SENSOR_STREAM = {**QOS_SENSOR_DATA, 'depth': STREAM_DEPTH}
QOS_DIAGNOSTICS = {'reliability': 'reliable', 'history': 'keep_last', 'depth': 10, 'durability': 'volatile'}


def joint_values(message, joints, *fields):
    """Per field of a JointState (``'position'``, ...), the values of ``joints`` in that order, matched by name.

    ``message`` is an rclpy JointState or one decoded by rosbags (arrays either way). None if a
    joint has no value in a field: absent from ``name``, or its field shorter than ``name``.
    """
    rows = []
    for field in fields:
        values = dict(zip(message.name, getattr(message, field).tolist(), strict=False))
        if not all(joint in values for joint in joints):
            return None
        rows.append([values[joint] for joint in joints])
    return rows


def stamp_ns(header):
    """A message header's stamp in integer nanoseconds; ``header`` from rclpy or decoded by rosbags."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
