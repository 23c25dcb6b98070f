"""emulator_node: the robot, emulated behind its own devices, for the robot's graph off the robot.

A thin adapter around :class:`balbot_sim.robot_emulator.RobotEmulator`: it
serves a Qik 2s9v1 and an encoder board on ptys (``qik_port``,
``encoder_port``, symlinks to the ptys) and an MPU-6050 on an I2C socket
(``i2c_socket``), and the robot's drivers (imu_node with ``bus_socket``,
encoder_node, qik_node) open them as they open the devices on the robot.
``robot.launch.yaml emulate:=true`` starts it and points the drivers at it.

Towards the operator it is sim_node: the robot starts **held** at
``initial_state`` (``hold_time`` < 0) until ``sim/release``; ``sim/push``
applies the ``push_*`` parameters now; ``sim/reset`` puts it back, held;
``sim/state`` is the ground truth (as sim_node's, published at ``rate``
while someone subscribes, stamped on this node's clock); its diagnostics
carry sim_node's hardware id and its ``held`` and ``fallen`` keys. So
``./balbot op``, the readiness contract and the analysis work unchanged.

The robot it *is*: ``emulated_parameter_set`` ('' for ``parameter_set``,
what the other nodes believe), wired as the ``left_motor``, ``motor_signs``,
``encoder_signs`` and ``imu_*_axis`` parameters say. The drivers' robot file
must describe that robot; a mismatch makes it fall, as on the robot.
"""

import math
from pathlib import Path

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from balbot_driver import qik_protocol as qp
from balbot_model import interface, params
from balbot_model.dynamics import STATE_NAMES
from balbot_model.health import ERROR, WARN, Health
from balbot_model.imu_axes import ImuAxes
from balbot_model.interface import STATE_JOINTS
from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.parameters import INT64_MAX, declare_parameter
from balbot_node.qos import SENSOR_DATA
from balbot_node.runtime import run_node
from balbot_node.scheduling import declare_realtime
from balbot_sim.push_parameters import configured_push, declare_push_parameters
from balbot_sim.robot_emulator import DevicePaths, EmulatorBusyError, Lines, RobotEmulator, Wiring

HELD = 'held at the initial state'
FALLEN = 'fallen: body on the ground'


class EmulatorNode(Node):
    def __init__(self):
        super().__init__('emulator_node')

        def declare(name, default, description, unit='', low=None, high=None, read_only=True):
            return declare_parameter(self, name, default, description, unit, low, high, read_only)

        believed = declare('parameter_set', 'mr_struggles_v1_1', 'the parameter set the other nodes believe')
        emulated = declare('emulated_parameter_set', '', "the parameter set the emulated robot is; '' for "
                           'parameter_set (name or path)')
        robot = params.load(emulated or believed)
        rate = declare('rate', 1.0 / robot.controller.control_period, 'sim/state publish rate', 'Hz', 1.0, 1000.0)
        physics_rate = declare('physics_rate', 1000.0, 'integration rate, also the IMU chip\'s sample rate', 'Hz',
                               100.0, 10000.0)
        initial_state = declare('initial_state', [0.0, math.radians(5.0), 0.0, 0.0],
                                'state the robot is held at, and reset to: [phi, theta, phi_dot, theta_dot]',
                                'rad, rad, rad/s, rad/s')
        seed = declare('seed', 0, 'seed of the IMU noise', '-', 0, INT64_MAX)
        hold_time = declare('hold_time', -1.0, 'let go this long after the start; < 0 held until sim/release, 0 free '
                            'from the start', 's', -1.0, 3600.0)
        ground_angle = declare('ground_contact_angle', math.pi / 2, '|theta| at which the body lies on the ground',
                               'rad', 0.1, math.pi / 2)
        declare_push_parameters(self)
        paths = DevicePaths(
            qik=declare('qik_port', '/tmp/balbot_emulator/qik', "the Qik's pty (a symlink), qik_node's port"),
            encoders=declare('encoder_port', '/tmp/balbot_emulator/encoders',
                             "the encoder board's pty (a symlink), encoder_node's port"),
            i2c=declare('i2c_socket', '/tmp/balbot_emulator/i2c.sock', "the MPU-6050's bus, imu_node's bus_socket"),
        )
        lines = Lines(
            qik_baud=declare('qik_baud', float(qp.MAX_BAUD), "the Qik's serial line", 'bit/s', 1200.0, 38400.0),
            encoder_baud=declare('encoder_baud', 57600.0, "the encoder board's serial line", 'bit/s', 1200.0,
                                 4e6),
            encoder_processing_time=declare('encoder_processing_time', 100e-6, "the board's time from a request to "
                                            'its reply', 's', 0.0, 0.1),
            i2c_clock_hz=declare('i2c_clock', 400e3, 'I2C bus clock (400 kHz fast mode; 100 kHz standard)', 'Hz',
                                 10e3, 1e6),
        )
        try:
            wiring = Wiring(
                left_motor=declare('left_motor', 'M0', "Qik output of the left wheel, 'M0' or 'M1'"),
                motor_signs=tuple(declare('motor_signs', [1, 1], '[left, right]: 1 where a positive Qik speed '
                                          'rolls that wheel forward, -1 where it is mounted the other way')),
                encoder_signs=tuple(declare('encoder_signs', [1, 1], '[left, right]: 1 where that channel counts '
                                            'up rolling forward')),
                imu_axes=ImuAxes(declare('imu_forward_axis', '+x', "the chip's axis pointing forward, signed"),
                                 declare('imu_up_axis', '+z', "the chip's axis pointing up, signed"),
                                 declare('imu_pitch_axis', '+y', "the chip's axis of the pitch rotation, signed")),
            )
        except ValueError as error:
            raise ValueError(f'emulator_node wiring: {error}') from None
        if len(initial_state) != 4 or not all(math.isfinite(v) for v in initial_state):
            raise ValueError(f'initial_state needs 4 finite values {list(STATE_NAMES)}, got {list(initial_state)}')
        if not abs(initial_state[1]) < ground_angle:
            raise ValueError(f'initial tilt {initial_state[1]} rad is already on the ground ({ground_angle} rad)')

        self.health = Health()
        declare_realtime(self, self.health)  # before the device threads start: they inherit the scheduling
        for path in (paths.qik, paths.encoders, paths.i2c):
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.emulator = RobotEmulator(robot, initial_state, paths, wiring, lines, seed, 1.0 / physics_rate,
                                      ground_angle, hold_time).start()
        self.get_logger().info(
            f'emulating {robot.name} on {paths.qik} (Qik, {lines.qik_baud:g} baud), {paths.encoders} (encoders, '
            f'{lines.encoder_baud:g} baud) and {paths.i2c} (MPU-6050, {lines.i2c_clock_hz / 1e3:g} kHz); held')
        self.reported_fall = False
        self.truth_cdr = CdrTemplate(
            JointState(name=list(STATE_JOINTS), position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0]),
            [*STAMP_FIELDS, 'position', 'velocity', 'effort'])
        self.truth_pub = self.create_publisher(JointState, interface.TOPIC_SIM_STATE, SENSOR_DATA)
        self.create_service(Trigger, interface.SERVICE_SIM_RESET, self.on_reset)
        self.create_service(Trigger, interface.SERVICE_SIM_RELEASE, self.on_release)
        self.create_service(Trigger, interface.SERVICE_SIM_PUSH, self.on_push)
        self.create_timer(1.0 / rate, self.on_truth_tick)
        self.diagnostics = DiagnosticsPublisher(self, self.health, f'{self.get_name()}: emulated robot',
                                                interface.HARDWARE_SIM, self.refresh_diagnostics)

    def on_truth_tick(self):
        """Integrate up to now (whether or not anyone listens), then publish the ground truth."""
        clock = self.emulator.clock()
        ros_ns = self.get_clock().now().nanoseconds
        sim_time, state, applied = self.emulator.ground_truth(clock)
        if self.emulator.twin.fallen and not self.reported_fall:
            self.reported_fall = True
            self.get_logger().warning(f'robot fell at t = {sim_time:.3f} s')
        if self.truth_pub.get_subscription_count() == 0:
            return
        stamp_ns = ros_ns - round((clock - self.emulator.origin - sim_time) * 1e9)  # the physics' instant
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        phi, theta, phi_dot, theta_dot = state
        self.truth_pub.publish(self.truth_cdr.pack(sec, nanosec, (phi, theta), (phi_dot, theta_dot), (applied, 0.0)))

    def on_release(self, request, response):
        self.emulator.release()
        response.success, response.message = True, 'released'
        return response

    def on_push(self, request, response):
        push = configured_push(self)
        self.emulator.push(push)
        response.success, response.message = True, f'pushing {push.force} N for {push.duration} s at {push.height} m'
        return response

    def on_reset(self, request, response):
        self.emulator.reset()
        self.reported_fall = False
        response.success, response.message = True, 'robot reset to its initial state, held'
        return response

    def refresh_diagnostics(self):
        emulator, twin = self.emulator, self.emulator.twin
        self.health.record('sim_time', twin.time)
        self.health.record(interface.KEY_HELD, twin.held)
        self.health.record(interface.KEY_FALLEN, twin.fallen)
        self.health.record('applied_torque', float(twin.applied.sum()))
        self.health.record('motor_voltages', ' '.join('coast' if v is None else f'{v:.3f}'
                                                      for v in emulator.wheel_voltages()))
        self.health.record('motor_currents', ' '.join(f'{current:.4f}' for current in twin.currents))
        self.health.record('qik_speed_commands', emulator.qik.speed_commands)
        self.health.record('qik_error_bits_seen', f'0x{emulator.qik.error_history:02X}')
        self.health.record('encoder_requests', emulator.encoders.requests)
        self.health.record('imu_reads', emulator.register_file.burst_reads)
        self.health.record('physics_overruns', emulator.physics_overruns)
        if twin.fallen:
            self.health.set_fault(FALLEN, ERROR)
        elif twin.held:
            self.health.set_fault(HELD, WARN)
        else:
            self.health.clear_fault()

    def close(self):
        """Remove the devices: the drivers' next read or write fails as with a pulled cable."""
        self.emulator.stop()


def main(args=None):
    run_node('emulator_node', EmulatorNode, args, EmulatorNode.close, start_errors=(EmulatorBusyError,))


if __name__ == '__main__':
    main()
