"""qik_node: the Pololu Qik 2s9v1 motor controller over pyserial, driven by ``wheel_torque``.

Subscribes (sensor-data QoS) to ``wheel_torque`` (sensor_msgs/JointState,
effort [N·m] per wheel, names ``left_wheel_joint``/``right_wheel_joint``)
and ``joint_states`` (each wheel's rate relative to the body [rad/s], for
the back-EMF feedforward). Each torque becomes a voltage through
:class:`balbot_model.motor.GearedMotor` and a signed 8-bit (or 7-bit) duty
of ``battery_voltage``. Publishes ``diagnostics`` at 1 Hz, and after every
speed or brake command written, ``motor_voltage`` (JointState, effort per
wheel): the terminal voltage that command sets, the quantized duty times
``battery_voltage`` in the wheel's forward sense. It is stamped when the
voltages take effect: the end of the write plus the line time of the bytes
up to each motor's command (10 bits a byte at ``baud``), the mean of the two
motors' (at 38400 baud, 0.78 ms after the write for compact commands). It is
what the motors were driven with, for identification
(:mod:`balbot_analysis.identify`).

Start-up, again after every reconnect: autobaud byte 0xAA, firmware version
query (a clear error if nothing answers), configuration parameters read and
written only where they differ (EEPROM): ``pwm_mode``, shut down on error
= 1 and ``serial_timeout``, so the Qik's own watchdog stops the motors if
this process dies. Then the motors brake until a fresh ``wheel_torque``.

Safety: a ``wheel_torque`` older than ``cmd_timeout`` (by receive time), or
one with non-finite or missing efforts, brakes the motors (speed 0). A
command stamped no later than the one before is dropped (``out_of_order_stamp``,
``duplicate_stamp``), answers to states and lqr_node's bridged outputs each in
their own order: the two carry stamps of two clocks. Bytes
that are no JointState, on any input, are counted (``torque_undecodable``,
``joint_states_undecodable``, ``state_undecodable``; longer than any such message:
``..._oversize``, undecoded) and do not brake. While a
node other than ``controller_node`` publishes ``wheel_torque``, only
commands answering one of the last ``state`` messages (their stamp, as
lqr_node's torques carry it) are used (:mod:`balbot_model.command_source`).
Commands answering one of those states that reached the Qik are counted
(``commands_answering_samples``, the readiness contract's proof that the
controller's torques reach the motors), and the time from their stamp (the
IMU sample's) to the end of their serial write is in diagnostics as
``latency_p50``, ``latency_p99``, ``latency_max``: the sensor-to-wire
latency of the whole chain, since the motors were last driven after at least
``RESTART_AFTER_REST`` at rest (as when lqr_node is armed after its zeros),
so that the figures describe the run, not the start-up. The error byte is
polled every ``error_poll_period`` and decoded into diagnostics. A lost port
is reported, the motors are treated as stopped, and it is reopened with
backoff. On shutdown both motors coast.
"""

import math
from collections import deque

from rclpy.node import Node
from sensor_msgs.msg import JointState

from balbot_driver import qik_protocol as qp
from balbot_driver.node_support import (
    ConfigurationError,
    RuntimeParameters,
    declare,
    load_parameter_set,
    monotonic,
    report_fault,
    run_driver,
)
from balbot_driver.qik_device import QikDevice, QikError
from balbot_driver.serial_link import PORT_ERRORS, SerialLink
from balbot_driver.timing import Backoff, Freshness
from balbot_driver.wheel_drive import WheelDrive
from balbot_model import interface
from balbot_model.health import WARN, Health
from balbot_model.interface import WHEEL_JOINTS, joint_values
from balbot_model.latency import LatencyHistogram
from balbot_node.cdr_input import create_cdr_subscription
from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate
from balbot_node.command_sources import CommandSourceWatch
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.qos import SENSOR_DATA
from balbot_node.scheduling import declare_realtime

QIK_SUPPLY_RANGE = (4.5, 13.5)  # V, the Qik 2s9v1's motor supply range
ERROR_HOLD = 5.0  # s a reported Qik error keeps the diagnostics at WARN
BRAKE_REPEAT = 0.05  # s between repeated brake commands while stale: keeps the Qik's watchdog fed
REMEMBERED_STATES = 100  # state stamps a command may answer (0.5 s at 200 Hz)
RESTART_AFTER_REST = 1.0  # s of motors at rest after which driving them restarts the latency figures


class RejectedTorqueError(ValueError):
    """A wheel_torque message that was not used; ``brake`` when it means the controller is unsure."""

    def __init__(self, reason, brake):
        super().__init__(reason)
        self.reason, self.brake = reason, brake


class QikNode(Node):
    """Qik 2s9v1 driver; see the module docstring."""

    def __init__(self):
        super().__init__('qik_node')
        robot = load_parameter_set(self)
        port = declare(self, 'port', '/dev/serial0', 'serial device of the Qik (or a udev symlink)')
        baud = declare(self, 'baud', qp.MAX_BAUD, 'baud rate [bit/s], 1200-38400', low=1200, high=qp.MAX_BAUD)
        self.protocol = declare(self, 'protocol', 'compact', "'compact' or 'pololu' (uses device_id)")
        self.device_id = declare(self, 'device_id', qp.DEFAULT_DEVICE_ID, 'Qik device id for the Pololu protocol',
                                 low=0, high=127)
        self.crc = declare(self, 'crc', False, 'append CRC-7 bytes (set when the CRC jumper is fitted)')
        left_motor = declare(self, 'left_motor', 'M0', "Qik output of the left wheel, 'M0' or 'M1'; right is the other")
        left_sign = declare(self, 'left_sign', 1, '+1 or -1 so that a positive left torque rolls forward',
                            low=-1, high=1)
        right_sign = declare(self, 'right_sign', 1, '+1 or -1 so that a positive right torque rolls forward',
                             low=-1, high=1)
        self.pwm_mode = declare(self, 'pwm_mode', 1, 'Qik parameter 1: 0 7-bit 31.5 kHz, 1 8-bit 15.7 kHz, 2, 3',
                                low=0, high=3)
        serial_timeout = declare(self, 'serial_timeout', 0.262, 'Qik watchdog (parameter 3) [s], 0.262-503',
                                 low=qp.serial_timeout_seconds(1), high=qp.serial_timeout_seconds(0x7F))
        battery_voltage = declare(
            self, 'battery_voltage', robot.drive.battery_voltage, 'motor supply voltage [V]', read_only=False,
            low=0.0, high=100.0,  # beyond any battery: the supply range stays the run-time check's, which names it
        )
        cmd_timeout = declare(self, 'cmd_timeout', 0.05, 'wheel_torque older than this brakes [s]', read_only=False,
                              low=0.0, high=1.0)
        speed_timeout = declare(self, 'speed_timeout', 0.1, 'joint_states older than this: no feedforward [s]',
                                low=0.001, high=10.0)
        self.feedforward = declare(self, 'back_emf_feedforward', True, 'add the back-EMF of the joint_states rate')
        self.error_poll_period = declare(self, 'error_poll_period', 1.0, 'period of error byte queries [s]',
                                         low=0.01, high=60.0)
        reply_timeout = declare(self, 'reply_timeout', 0.1, 'longest wait for a Qik reply [s]',
                                low=0.001, high=1.0)

        self._validate(baud, left_motor, (left_sign, right_sign), serial_timeout, battery_voltage, cmd_timeout)
        for name, value in (
            ('speed_timeout', speed_timeout),
            ('error_poll_period', self.error_poll_period),
            ('reply_timeout', reply_timeout),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigurationError(f'{name} must be > 0 s, got {value}')
        self.wanted_parameters = {
            qp.PARAM_PWM: self.pwm_mode,
            qp.PARAM_SHUTDOWN_ON_ERROR: 1,
            qp.PARAM_SERIAL_TIMEOUT: qp.serial_timeout_value(serial_timeout),
        }
        self.baud = baud
        left_index = 0 if left_motor == 'M0' else 1
        self.motor_index = {WHEEL_JOINTS[0]: left_index, WHEEL_JOINTS[1]: 1 - left_index}
        self.signs = {WHEEL_JOINTS[0]: left_sign, WHEEL_JOINTS[1]: right_sign}
        self.drives = {wheel: WheelDrive(robot.motor, battery_voltage) for wheel in WHEEL_JOINTS}
        self.torque = Freshness(cmd_timeout)
        self.wheel_speeds = {wheel: 0.0 for wheel in WHEEL_JOINTS}
        self.speed_freshness = Freshness(speed_timeout)
        RuntimeParameters(
            self,
            {
                'battery_voltage': (_in_supply_range, f'must be within the Qik supply range {QIK_SUPPLY_RANGE} V'),
                'cmd_timeout': (lambda value: math.isfinite(value) and 0.0 < value <= 1.0, 'must be in (0, 1] s'),
            },
            self._apply,
        )

        self.link = SerialLink(port, baud, reply_timeout, Backoff(0.1, 2.0))
        self.qik = None  # set once the start-up handshake succeeded on the open port
        self.health = Health()
        declare_realtime(self, self.health)
        self.command_sources = CommandSourceWatch(self, self.health)
        self.state_stamps = deque(maxlen=REMEMBERED_STATES)
        self.last_logged_fault = None
        # The newest stamp of each stream: answers carry the state's (sensor) stamp, lqr_node's bridged outputs
        # its own clock, later than the sample its next answer answers: one order for both would drop that answer.
        self.last_stamps = {True: None, False: None}  # answers a state -> stamp [ns]
        self.next_error_poll = 0.0
        self.last_qik_error = None  # (time, text)
        self.error_counts = {name: 0 for name in qp.ERROR_BITS.values()}
        self.eeprom_writes = 0
        self.stale_stops = 0
        self.answered_commands = 0  # commands answering a state that reached the Qik
        self.latency = LatencyHistogram()  # their stamp to the end of the serial write [s]
        self.resting_since = monotonic()  # when the motors were last set to rest (speed 0 or braked), None if driven
        self.motors_driven = False
        # Bytes decoded by rosbags (balbot_node.cdr_input), so that bytes which are no message are counted.
        # Not a reason to brake: a serialized publisher is not the controller, so it can't stop the wheels.
        for topic, callback, stream in ((interface.TOPIC_WHEEL_TORQUE, self.on_wheel_torque, 'torque'),
                                        (interface.TOPIC_JOINT_STATES, self.on_joint_states, 'joint_states'),
                                        (interface.TOPIC_STATE, self.on_state, 'state')):
            create_cdr_subscription(self, JointState, topic, callback, SENSOR_DATA,
                                    lambda reason, stream=stream: self.health.reject(f'{stream}_{reason}'))
        self.voltage_pub = self.create_publisher(JointState, interface.TOPIC_MOTOR_VOLTAGE, SENSOR_DATA)
        self.voltage_cdr = CdrTemplate(JointState(name=list(WHEEL_JOINTS), effort=[0.0, 0.0]),
                                       [*STAMP_FIELDS, 'effort'])
        self.health.record('port', port)
        self.diagnostics = DiagnosticsPublisher(self, self.health, f'{self.get_name()}: Qik 2s9v1',
                                                interface.HARDWARE_DRIVE, lambda: self.latency.record(self.health))
        self.next_brake = 0.0
        # Staleness is checked every cmd_timeout / 10 (at most 5 ms), so a brake is at most 10 % late.
        self.timer = self.create_timer(min(cmd_timeout / 10.0, 0.005), self.service)

    def _validate(self, baud, left_motor, signs, serial_timeout, battery_voltage, cmd_timeout):
        problems = []
        if not 1200 <= baud <= qp.MAX_BAUD:
            problems.append(f'baud must be 1200-{qp.MAX_BAUD} (the Qik autobauds up to 38400), got {baud}')
        if self.protocol not in ('compact', 'pololu'):
            problems.append(f"protocol must be 'compact' or 'pololu', got {self.protocol!r}")
        if not 0 <= self.device_id <= 127:
            problems.append(f'device_id must be 0-127, got {self.device_id}')
        if left_motor not in ('M0', 'M1'):
            problems.append(f"left_motor must be 'M0' or 'M1', got {left_motor!r}")
        if any(sign not in (1, -1) for sign in signs):
            problems.append(f'left_sign and right_sign must be 1 or -1, got {signs}')
        if self.pwm_mode not in range(4):
            problems.append(f'pwm_mode must be 0-3, got {self.pwm_mode}')
        if not qp.serial_timeout_seconds(1) <= serial_timeout <= qp.serial_timeout_seconds(0x7F):
            problems.append(f'serial_timeout must be 0.262-503 s (the watchdog must stay on), got {serial_timeout}')
        if not _in_supply_range(battery_voltage):
            problems.append(f'battery_voltage must be within {QIK_SUPPLY_RANGE} V, got {battery_voltage}')
        if not (math.isfinite(cmd_timeout) and 0.0 < cmd_timeout <= 1.0):
            problems.append(f'cmd_timeout must be in (0, 1] s, got {cmd_timeout}')
        if problems:
            raise ConfigurationError('; '.join(problems))

    def _apply(self, changes):
        if 'battery_voltage' in changes:
            for drive in self.drives.values():
                drive.battery_voltage = float(changes['battery_voltage'])
        if 'cmd_timeout' in changes:
            self.torque.timeout = float(changes['cmd_timeout'])

    # --- connection ------------------------------------------------------
    def service(self):
        now = monotonic()
        if self.qik is None:
            self.connect(now)
            return
        try:
            if not self.torque.fresh(now) and (self.motors_driven or now >= self.next_brake):
                self.brake(now)
            if now >= self.next_error_poll:
                self.poll_error_byte(now)
        except (QikError, *PORT_ERRORS) as error:
            self.on_port_lost(error, now)
            return
        self.update_fault(now)

    def connect(self, now):
        if not self.link.connect(now):
            if self.link.last_error is not None:
                self._report_fault(f'{self.link.last_error}; motors treated as stopped')
            return
        qik = QikDevice(self.link.port, self.protocol, self.device_id, self.crc, self.link.describe())
        try:
            self.handshake(qik)
        except QikError as error:
            self.link.close()
            self.link.backoff.failed(now)
            self._report_fault(f'{error}; motors treated as stopped, retrying')
            return
        except PORT_ERRORS as error:
            self.on_port_lost(error, now)
            return
        self.qik = qik
        self.health.record('connections', self.link.connections)
        self.torque.forget()  # drive again only on a command that arrives from now on
        self.next_error_poll = now + self.error_poll_period
        self.health.clear_fault()
        self.last_logged_fault = None

    def handshake(self, qik):
        """Autobaud, identify, configure (EEPROM only where needed), clear errors, brake."""
        qik.autobaud()
        version = qik.firmware_version()
        written = qik.configure(self.wanted_parameters)
        for number, (old, new) in written.items():
            self.get_logger().warning(f'Qik parameter {number} ({qp.PARAMETER_NAMES[number]}): {old} -> {new} (EEPROM)')
        self.eeprom_writes += len(written)
        self.health.record('eeprom_writes', self.eeprom_writes)
        leftover = qik.error_byte()  # e.g. a format error from our 0xAA if the Qik had autobauded already
        self.health.record('startup_error_byte', 'unreadable (noise)' if leftover is None else f'0x{leftover:02X}')
        qik.set_speeds((0, 0))
        self.motors_driven = False
        self.health.record('firmware_version', version)
        timeout = qp.serial_timeout_seconds(self.wanted_parameters[qp.PARAM_SERIAL_TIMEOUT])
        self.get_logger().info(
            f'Qik 2s9v1 firmware {version} on {self.link.describe()}: {self.protocol} protocol, '
            f'crc {"on" if self.crc else "off"}, pwm mode {self.pwm_mode}, watchdog {timeout:.3f} s'
        )

    def on_port_lost(self, error, now):
        self.link.lost(error, now)
        self.qik = None
        self.motors_driven = False
        self._note_rest(now)
        self.torque.forget()
        self._report_fault(f'{self.link.last_error}; motors treated as stopped, reconnecting')

    # --- commands --------------------------------------------------------
    def on_wheel_torque(self, message):
        now = monotonic()
        stamp = interface.stamp_ns(message.header)
        answers_a_state = stamp in self.state_stamps
        try:
            efforts = self.parse_torque(message, stamp, answers_a_state)
        except RejectedTorqueError as rejection:
            self.health.reject(rejection.reason)
            if rejection.brake:
                self.torque.forget()
                self._send_safely(lambda: self.brake(now), now)
            return
        self.torque.received(now)
        speeds = self.motor_speeds(efforts, now)
        if self._send_safely(lambda: self.drive(speeds, now), now) and answers_a_state:
            self.latency.add((self.get_clock().now().nanoseconds - stamp) * 1e-9)
            self.answered_commands += 1
            self.health.record(interface.KEY_ANSWERED_COMMANDS, self.answered_commands)

    def parse_torque(self, message, stamp, answers_a_state):
        """{wheel: effort [N·m]} from a wheel_torque message stamped ``stamp`` [ns], or a RejectedTorqueError."""
        last = self.last_stamps[answers_a_state]
        if stamp and last is not None and stamp <= last:
            raise RejectedTorqueError('out_of_order_stamp' if stamp < last else 'duplicate_stamp', brake=False)
        wheels = joint_values(message, WHEEL_JOINTS, 'effort')
        if len(message.effort) != len(message.name) or wheels is None:
            raise RejectedTorqueError('bad_names', brake=True)
        efforts = dict(zip(WHEEL_JOINTS, wheels[0], strict=True))
        if not all(math.isfinite(effort) for effort in efforts.values()):
            raise RejectedTorqueError('non_finite_effort', brake=True)
        rejection = self.command_sources.rejection(answers_a_state)
        if rejection is not None:
            raise RejectedTorqueError(rejection, brake=False)
        if stamp:
            self.last_stamps[answers_a_state] = stamp
        return efforts

    def on_state(self, message):
        """Remember the stamp: a command carrying it answers this state (lqr_node's do)."""
        self.state_stamps.append(interface.stamp_ns(message.header))

    def on_joint_states(self, message):
        wheels = joint_values(message, WHEEL_JOINTS, 'velocity')
        if len(message.velocity) != len(message.name) or wheels is None:
            self.health.reject('joint_states_bad_names')
            return
        speeds = dict(zip(WHEEL_JOINTS, wheels[0], strict=True))
        if not all(math.isfinite(speed) for speed in speeds.values()):
            self.health.reject('joint_states_non_finite')
            return
        self.wheel_speeds = speeds
        self.speed_freshness.received(monotonic())

    def motor_speeds(self, efforts, now):
        """Signed Qik speeds (M0, M1) for wheel efforts, with back-EMF feedforward."""
        use_speed = self.feedforward and self.speed_freshness.fresh(now)
        if self.feedforward and not use_speed:
            self.health.reject('stale_joint_states')
        speeds = [0, 0]
        for wheel, effort in efforts.items():
            relative_speed = self.wheel_speeds[wheel] if use_speed else 0.0
            duty, saturated = self.drives[wheel].duty(effort, relative_speed)
            if saturated:
                self.health.reject('saturated_torque')
            speeds[self.motor_index[wheel]] = qp.speed_from_duty(self.signs[wheel] * duty, self.pwm_mode)
        return tuple(speeds)

    def drive(self, speeds, now):
        self.publish_voltages(speeds, self.qik.set_speeds(speeds))
        self.motors_driven = any(speeds)
        self.health.record('motor_speeds_m0_m1', f'{speeds[0]} {speeds[1]}')
        self._note_rest(now)

    def brake(self, now):
        self.next_brake = now + BRAKE_REPEAT
        if self.motors_driven:
            self.stale_stops += 1
            self.health.record('stops', self.stale_stops)
        self.publish_voltages((0, 0), self.qik.set_speeds((0, 0)))
        self.motors_driven = False
        self.health.record('motor_speeds_m0_m1', '0 0')
        self._note_rest(now)

    def publish_voltages(self, speeds, sizes):
        """``motor_voltage`` for Qik speeds (M0, M1) just written in commands of ``sizes`` bytes: per wheel, in its
        forward sense [V], stamped when they take effect on average (module docstring)."""
        full_scale = qp.max_speed(self.pwm_mode)
        voltages = [self.signs[wheel] * speeds[self.motor_index[wheel]] / full_scale
                    * self.drives[wheel].battery_voltage for wheel in WHEEL_JOINTS]
        line_time = 10.0 / self.baud * (sizes[0] + (sizes[0] + sizes[1])) / 2.0  # M0's bytes, then M1's after them
        stamp = self.get_clock().now().nanoseconds + round(line_time * 1e9)
        self.voltage_pub.publish(self.voltage_cdr.pack(stamp // 1_000_000_000, stamp % 1_000_000_000, voltages))

    def _note_rest(self, now):
        """Follow rest and driving; driving after RESTART_AFTER_REST at rest restarts the latency figures."""
        if not self.motors_driven:
            self.resting_since = now if self.resting_since is None else self.resting_since
        elif self.resting_since is not None:
            if now - self.resting_since >= RESTART_AFTER_REST:
                self.latency = LatencyHistogram()
            self.resting_since = None

    def _send_safely(self, send, now):
        """``send()`` to a connected Qik; True if it went out."""
        if self.qik is None:
            return False  # not connected: the motors are treated as stopped
        try:
            send()
        except PORT_ERRORS as error:
            self.on_port_lost(error, now)
            return False
        return True

    # --- diagnostics -----------------------------------------------------
    def poll_error_byte(self, now):
        self.next_error_poll = now + self.error_poll_period
        error_byte = self.qik.error_byte()
        if error_byte is None:
            self.health.reject('error_byte_noise')  # not an answer the Qik could give: no false alarm
            return
        if not error_byte:
            return
        names = qp.decode_error_byte(error_byte)
        for name in names:
            self.error_counts[name] += 1
            self.health.record(f'qik_error_{name}', self.error_counts[name])
        text = f'Qik error byte 0x{error_byte:02X}: {", ".join(names) or "unused bits"}'
        self.health.record('last_error_byte', text)
        self.last_qik_error = (now, text)
        self.get_logger().warning(text)

    def update_fault(self, now):
        if self.last_qik_error is not None and now - self.last_qik_error[0] < ERROR_HOLD:
            self.health.set_fault(self.last_qik_error[1], WARN)
        elif self.health.fault is not None:
            self.health.clear_fault()

    _report_fault = report_fault

    def coast_and_close(self):
        """Both motors coast, then the port closes (shutdown)."""
        if self.qik is not None:
            try:
                self.qik.coast()
            except PORT_ERRORS:
                pass  # the port is gone; the Qik's serial timeout stops the motors
        self.link.close()


def _in_supply_range(value):
    return isinstance(value, (int, float)) and QIK_SUPPLY_RANGE[0] <= value <= QIK_SUPPLY_RANGE[1]


def main(args=None):
    run_driver(QikNode, 'qik_node', QikNode.coast_and_close, args)


if __name__ == '__main__':
    main()
