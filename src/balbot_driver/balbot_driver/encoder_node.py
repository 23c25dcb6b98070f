"""encoder_node: wheel encoders through a microcontroller on serial, publishing ``joint_states``.

The board speaks the ROSArduinoBridge protocol (:mod:`balbot_driver.encoder_protocol`),
so its stock firmware works. At ``rate`` the node sends ``e\\r``, parses
``<left> <right>`` and publishes sensor_msgs/JointState on ``joint_states``
(sensor-data QoS): ``left_wheel_joint`` and ``right_wheel_joint``, angle of
each wheel relative to the body ψ = φ − θ [rad] and its filtered rate
[rad/s], stamped when the request was sent (the firmware latches the
counts when the command arrives, a few hundred µs later). A reply that
comes back later than ``reply_timeout`` after the request is rejected as
``late_reply``: when its counts were latched is not known well enough to
stamp them, so the stamp is never off by more than ``reply_timeout``.

Garbage, partial, missing and late replies and counter jumps are rejected and
counted in ``diagnostics``. A port that disappears is reported and reopened
with backoff; angles continue from where they were (the board may have
reset to zero, as an Arduino does when its port opens).
"""

import math

from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState

from balbot_driver.encoder_protocol import DEFAULT_BAUD, EncoderLineError, parse_counts, request_counts
from balbot_driver.node_support import (
    ConfigurationError,
    RuntimeParameters,
    declare,
    load_parameter_set,
    monotonic,
    report_fault,
    run_driver,
)
from balbot_driver.serial_link import PORT_ERRORS, SerialLink
from balbot_driver.timing import Backoff
from balbot_driver.wheel_odometry import RejectedReadingError, WheelOdometry
from balbot_model import interface
from balbot_model.health import Health
from balbot_model.interface import WHEEL_JOINTS
from balbot_model.motor import GearedMotor
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.qos import SENSOR_DATA
from balbot_node.scheduling import declare_realtime


class EncoderNode(Node):
    """Wheel-encoder driver; see the module docstring."""

    def __init__(self):
        super().__init__('encoder_node')
        robot = load_parameter_set(self)
        counts_per_rev = robot.sensors.encoder_counts_per_motor_rev * robot.motor.gear_ratio
        motor = GearedMotor(robot.motor)
        no_load_speed = motor.no_load_speed(robot.drive.battery_voltage)
        # A free (lifted) wheel accelerates fastest: stall torque on one wheel and its geared rotor.
        free_wheel_inertia = (robot.body.wheel_inertia + robot.body.geared_rotor_inertia) / 2.0
        free_wheel_acceleration = motor.stall_torque(robot.drive.battery_voltage) / free_wheel_inertia
        port = declare(self, 'port', '/dev/ttyACM0', 'serial device of the encoder board (or a udev symlink)')
        baud = declare(self, 'baud', DEFAULT_BAUD, 'baud rate [bit/s]', low=0, high=2**63 - 1)
        self.rate = declare(self, 'rate', 100.0, 'poll and publish rate [Hz]', low=1.0, high=1000.0)
        reply_timeout = declare(self, 'reply_timeout', 0.008, 'longest wait for a reply [s]; below 1/rate',
                                low=0.0001, high=1.0)
        counts_per_rev = declare(
            self, 'counts_per_wheel_rev', counts_per_rev, 'encoder counts per wheel turn [-] (512 x 9.1 by default)',
            low=1.0, high=1e7,
        )
        left_sign = declare(self, 'left_sign', 1, '+1 or -1 so that forward rolling counts up (left wheel)',
                            low=-1, high=1)
        right_sign = declare(self, 'right_sign', 1, '+1 or -1 so that forward rolling counts up (right wheel)',
                             low=-1, high=1)
        max_speed = declare(
            self,
            'max_wheel_speed',
            1.5 * no_load_speed,
            'fastest plausible wheel speed relative to the body [rad/s]; faster count changes are jumps',
            low=0.1,
            high=1e4,
        )
        max_acceleration = declare(
            self,
            'max_wheel_acceleration',
            free_wheel_acceleration,
            'largest plausible change of the wheel speed [rad/s^2]; a reading beyond it is a jump '
            '(default: stall torque on a free wheel)',
            low=1.0,
            high=1e7,
        )
        time_constant = declare(
            self, 'velocity_time_constant', 0.02, 'low-pass time constant of the rates [s]; 0 = raw', read_only=False,
            low=0.0, high=10.0,
        )
        self.startup_delay = declare(self, 'startup_delay', 2.0, 'wait after opening the port [s] (Arduino reset)',
                                     low=0.0, high=60.0)
        self.silence_timeout = declare(self, 'silence_timeout', 0.5, 'no valid reply for this long is an error [s]',
                                       low=0.01, high=60.0)

        if not (math.isfinite(self.rate) and self.rate > 0.0):
            raise ConfigurationError(f'rate must be > 0 Hz, got {self.rate}')
        if not 0.0 < reply_timeout < 1.0 / self.rate:
            raise ConfigurationError(
                f'reply_timeout must be in (0, 1/rate = {1.0 / self.rate:.4f}) s, got {reply_timeout}'
            )
        if not self.silence_timeout > 0.0:
            raise ConfigurationError(f'silence_timeout must be > 0 s, got {self.silence_timeout}')
        if self.startup_delay < 0.0:
            raise ConfigurationError(f'startup_delay must be >= 0 s, got {self.startup_delay}')
        try:
            self.odometry = WheelOdometry(counts_per_rev, (left_sign, right_sign), max_speed, time_constant,
                                          max_acceleration)
        except ValueError as error:
            raise ConfigurationError(str(error)) from error
        RuntimeParameters(
            self,
            {
                'velocity_time_constant': (lambda value: math.isfinite(value) and value >= 0.0, 'must be >= 0 s'),
            },
            self._apply,
        )

        self.link = SerialLink(port, baud, reply_timeout, Backoff(0.1, 2.0))
        self.opened_at = None
        self.last_valid = None
        self.health = Health()
        declare_realtime(self, self.health)
        self.last_logged_fault = None
        self.published = 0
        self.publisher = self.create_publisher(JointState, interface.TOPIC_JOINT_STATES, SENSOR_DATA)
        self.diagnostics = DiagnosticsPublisher(self, self.health, f'{self.get_name()}: wheel encoders', port)
        self.timer = self.create_timer(1.0 / self.rate, self.tick)

    def _apply(self, changes):
        self.odometry.time_constant = changes.get('velocity_time_constant', self.odometry.time_constant)

    def tick(self):
        now = monotonic()
        if not self.link.is_open:
            self.connect(now)
            return
        if now < self.opened_at:
            return
        self.poll(now)

    def connect(self, now):
        if self.link.connect(now):
            self.opened_at = self.last_valid = now + self.startup_delay
            self.health.record('connections', self.link.connections)
            self.odometry.mark_discontinuity()
            self.health.clear_fault()
            self.last_logged_fault = None
            self.get_logger().info(f'opened {self.link.describe()}')
        elif self.link.last_error is not None:
            self._report_fault(self.link.last_error)

    def poll(self, now):
        try:
            line, sent = request_counts(self.link.port, monotonic)
            # The stamp is when the request went out, on the node's clock (the counts are latched on its arrival).
            stamp = self.get_clock().now() - Duration(nanoseconds=round((monotonic() - sent) * 1e9))
            angles_and_rates = self.odometry.update(parse_counts(line), sent)
        except PORT_ERRORS as error:
            self.link.lost(error, now)
            self.odometry.mark_discontinuity()
            self._report_fault(f'{self.link.last_error}; reconnecting')
            return
        except (EncoderLineError, RejectedReadingError) as error:
            self.health.reject(error.reason)
            self.check_silence(now)
            return
        self.last_valid = now
        if self.health.fault is not None:
            self.health.clear_fault()
            self.last_logged_fault = None
        self.health.record('counter_restarts', self.odometry.counter_restarts)
        if angles_and_rates is not None:
            self.publish(stamp, *angles_and_rates)

    def check_silence(self, now):
        if now - self.last_valid > self.silence_timeout:
            self._report_fault(
                f'no valid counts from the encoder board on {self.link.describe()} for over {self.silence_timeout} s: '
                'check the port, the baud rate and that it runs ROSArduinoBridge-compatible firmware'
            )

    def publish(self, stamp, angles, rates):
        message = JointState()
        message.header.stamp = stamp.to_msg()
        message.name = list(WHEEL_JOINTS)
        message.position = [float(value) for value in angles]
        message.velocity = [float(value) for value in rates]
        self.publisher.publish(message)
        self.published += 1
        self.health.record('published', self.published)

    _report_fault = report_fault

    def close(self):
        self.link.close()


def main(args=None):
    run_driver(EncoderNode, 'encoder_node', EncoderNode.close, args)


if __name__ == '__main__':
    main()
