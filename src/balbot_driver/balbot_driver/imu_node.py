"""imu_node: the MPU-6050 over I2C (smbus2), publishing ``imu/data_raw`` (REP-145).

Publishes sensor_msgs/Imu on ``imu/data_raw`` (sensor-data QoS): angular
rate [rad/s] and specific force including gravity [m/s²] in ``frame_id``,
``orientation_covariance[0] = -1`` (no orientation), diagonal covariances
from parameters, stamped at the read. And ``diagnostics`` at 1 Hz.

The stamp is taken just before the burst read; the chip latches its data
registers when the read starts on the bus. A read that takes longer than
``max_read_time`` (the host stalled in it or before it reached the bus) is
counted as ``late_read`` and not published, since nobody can say when its
data were latched; so a published stamp is off by less than
``max_read_time``. (A 14-byte burst takes about 1.5 ms at the Raspberry
Pi's default 100 kHz, 0.4 ms at 400 kHz.)

Start-up: open the bus, check WHO_AM_I, reset, wake on the gyro clock,
configure ranges, DLPF and sample-rate divider, read them back. Then one
14-byte burst read per sample at ``rate``. With ``calibration_samples`` > 0
the first N samples (robot still) give the gyro zero-rate offset (§6.1) and
nothing is published until it is known.

An I/O error loses that sample (nothing is published for it), is counted,
and the read is retried with backoff. After ``io_error_timeout`` of
failures the node reports an error and sets the chip up again, as after a
brown-out, before it trusts its data; it never exits over a bus fault.

Parameters (units in each description). ``bus_socket`` names the socket of
an emulated bus in another process instead of ``/dev/i2c-<bus>``
(:mod:`balbot_driver.emulators.i2c_socket`: the robot emulator of balbot_sim
serves its MPU-6050 there). ``bus_emulator: true`` replaces the bus by
:class:`balbot_driver.emulators.mpu6050_emulator.Mpu6050Emulator` built from
``emulator_scenario`` (a YAML of its arguments), in this process: that is
how the unit-level tests run the real node without a chip.
"""

import math

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu

from balbot_driver.mpu6050 import Mpu6050, Mpu6050Error, Mpu6050Settings
from balbot_driver.node_support import (
    ConfigurationError,
    RuntimeParameters,
    declare,
    load_parameter_set,
    monotonic,
    report_fault,
    run_driver,
)
from balbot_driver.timing import Backoff
from balbot_model import interface
from balbot_model.gyro_calibration import GyroCalibration
from balbot_model.health import Health
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.qos import SENSOR_DATA
from balbot_node.scheduling import declare_realtime


class ImuNode(Node):
    """MPU-6050 driver; see the module docstring."""

    def __init__(self):
        super().__init__('imu_node')
        robot = load_parameter_set(self)
        gyro_variance = robot.sensors.gyro_noise_std**2
        accel_variance = robot.body.gravity**2 * robot.sensors.accel_angle_variance
        self.bus_number = declare(self, 'bus', 1, 'I2C bus number: the device is /dev/i2c-<bus>',
                                  low=0, high=2**63 - 1)
        self.address = declare(self, 'address', 0x68, 'I2C address: 104 (0x68, AD0 low) or 105 (0x69, AD0 high)',
                               low=0x68, high=0x69)
        self.rate = declare(self, 'rate', 1.0 / robot.controller.control_period, 'read and publish rate [Hz]',
                            low=0.0, high=8000.0)  # the chip samples at 8 kHz at most
        gyro_range = declare(self, 'gyro_range', 250, 'gyro full scale [deg/s]: 250, 500, 1000 or 2000',
                             low=250, high=2000)
        accel_range = declare(self, 'accel_range', 2, 'accelerometer full scale [g]: 2, 4, 8 or 16', low=2, high=16)
        dlpf = declare(self, 'dlpf', 3, 'DLPF_CFG 0-6 (0 off, 3 = 44/42 Hz, 6 = 5 Hz) [-]', low=0, high=6)
        divider = declare(self, 'sample_rate_divider', 0, 'SMPLRT_DIV: chip rate = 1 kHz (8 kHz if dlpf 0) / (1 + div)',
                          low=0, high=255)
        self.frame_id = declare(self, 'frame_id', 'imu_link', 'frame of the published vectors', read_only=False)
        self.gyro_variance = declare(
            self, 'angular_velocity_variance', gyro_variance, 'per-axis gyro variance [(rad/s)^2]', read_only=False,
            low=0.0, high=1.0,
        )
        self.accel_variance = declare(
            self, 'linear_acceleration_variance', accel_variance, 'per-axis accel variance [(m/s^2)^2]',
            read_only=False, low=0.0, high=100.0,
        )
        calibration_samples = declare(
            self, 'calibration_samples', 0, 'start-up gyro samples to average; 0 = off (kalman_node calibrates)',
            low=0, high=2**63 - 1,
        )
        calibration_max_std = declare(
            self,
            'calibration_max_std',
            10.0 * robot.sensors.gyro_noise_std,
            'largest gyro standard deviation of a still robot during calibration [rad/s]',
            low=0.0,
            high=1.0,
        )
        self.io_error_timeout = declare(self, 'io_error_timeout', 0.5, 'failing reads before an error and re-setup [s]',
                                        low=0.01, high=60.0)
        self.max_read_time = declare(self, 'max_read_time', 0.003, 'a burst read taking longer is dropped as '
                                     'late_read: its stamp would be off by more [s]', low=0.0001, high=1.0)
        self.bus_socket = declare(self, 'bus_socket', '', "Unix socket of an emulated I2C bus to use instead of "
                                  "/dev/i2c-<bus> (balbot_sim's emulator_node); '' for the real bus")
        self.use_emulator = declare(self, 'bus_emulator', False, 'test only: use the emulated register file')
        self.scenario = declare(self, 'emulator_scenario', '', 'test only: YAML arguments of the emulator')

        try:
            self.settings = Mpu6050Settings(gyro_range, accel_range, dlpf, divider)
            self.calibration = GyroCalibration(calibration_samples, calibration_max_std)
        except ValueError as error:
            raise ConfigurationError(str(error)) from error
        self._check_rates()
        for name, value in (
            ('angular_velocity_variance', self.gyro_variance),
            ('linear_acceleration_variance', self.accel_variance),
        ):
            if not _non_negative(value):
                raise ConfigurationError(f'{name} must be a finite number >= 0, got {value}')
        RuntimeParameters(
            self,
            {
                'angular_velocity_variance': (_non_negative, 'must be a finite number >= 0 (rad/s)^2'),
                'linear_acceleration_variance': (_non_negative, 'must be a finite number >= 0 (m/s^2)^2'),
                'frame_id': (lambda value: bool(str(value).strip()), 'must not be empty'),
            },
            self._apply,
        )

        if self.bus_socket:
            self.bus_name = f'the emulated bus {self.bus_socket}'
        else:
            self.bus_name = f'/dev/i2c-{self.bus_number}' + (' (emulated)' if self.use_emulator else '')
        self.health = Health()
        declare_realtime(self, self.health)
        self.bus = None
        self.chip = None
        self.ready = False
        self.setup_backoff = Backoff(0.1, 2.0)
        self.read_backoff = Backoff(1.0 / self.rate, 1.0)
        self.failing_since = None
        self.last_logged_fault = None
        self.published = 0
        self.publisher = self.create_publisher(Imu, interface.TOPIC_IMU_RAW, SENSOR_DATA)
        self.diagnostics = DiagnosticsPublisher(
            self, self.health, f'{self.get_name()}: MPU-6050', f'{self.bus_name} 0x{self.address:02X}'
        )
        self.timer = self.create_timer(1.0 / self.rate, self.tick)

    def _check_rates(self):
        if not (math.isfinite(self.rate) and self.rate > 0.0):
            raise ConfigurationError(f'rate must be > 0 Hz, got {self.rate}')
        if self.rate > self.settings.sample_rate:
            raise ConfigurationError(
                f'rate {self.rate} Hz exceeds the chip sample rate {self.settings.sample_rate} Hz '
                '(dlpf, sample_rate_divider): samples would repeat'
            )
        if self.address not in (0x68, 0x69):
            raise ConfigurationError(f'address must be 104 (0x68) or 105 (0x69), got {self.address}')

    def _apply(self, changes):
        self.gyro_variance = changes.get('angular_velocity_variance', self.gyro_variance)
        self.accel_variance = changes.get('linear_acceleration_variance', self.accel_variance)
        self.frame_id = changes.get('frame_id', self.frame_id)

    def tick(self):
        now = monotonic()
        if not self.ready:
            if self.setup_backoff.ready(now):
                self.set_up(now)
            return
        if self.read_backoff.ready(now):
            self.read_and_publish(now)

    def set_up(self, now):
        """Open the bus and configure the chip; on failure report and retry later."""
        try:
            if self.bus is None:
                self.bus = self._open_bus()
            self.chip = Mpu6050(self.bus, self.address, self.settings, self.bus_name)
            self.chip.setup()
        except (Mpu6050Error, OSError) as error:
            self.setup_backoff.failed(now)
            self._report_fault(str(error))
            return
        self.setup_backoff.succeeded()
        self.read_backoff.succeeded()
        self.failing_since = None
        self.ready = True
        self.health.clear_fault()
        self.last_logged_fault = None
        settings = self.settings
        self.get_logger().info(
            f'MPU-6050 on {self.bus_name} 0x{self.address:02X}: +-{settings.gyro_range_dps} deg/s, '
            f'+-{settings.accel_range_g} g, DLPF {settings.dlpf}, chip {settings.sample_rate:g} Hz, '
            f'read {self.rate:g} Hz'
        )

    def _open_bus(self):
        if self.bus_socket:
            from balbot_driver.emulators.i2c_socket import SocketBus

            return SocketBus(self.bus_socket, timeout=self.max_read_time + 0.1)
        if self.use_emulator:
            from balbot_driver.emulators.mpu6050_emulator import Mpu6050Emulator

            return Mpu6050Emulator.from_scenario(self.scenario) if self.scenario else Mpu6050Emulator()
        import smbus2

        try:
            return smbus2.SMBus(self.bus_number)
        except OSError as error:
            raise Mpu6050Error(
                f'cannot open {self.bus_name}: {error.strerror} (enable I2C, e.g. dtparam=i2c_arm=on, and add '
                'the user to group i2c)'
            ) from error

    def read_and_publish(self, now):
        stamp = self.get_clock().now()  # ``now`` was read just before it: the late check spans stamp and read
        try:
            sample = self.chip.read_sample()
        except OSError as error:
            self.on_read_error(error, now)
            return
        self.read_backoff.succeeded()
        self.failing_since = None
        if self.health.fault is not None:
            self.health.clear_fault()
        if monotonic() - now > self.max_read_time:
            self.health.reject('late_read')  # the bus worked: a stall, not a fault
            return
        self.health.record('temperature_c', sample.temperature)
        if not self.calibration.done:
            self.calibrate(sample.angular_velocity)
            return
        self.publish(stamp, self.calibration.correct(sample.angular_velocity), sample.acceleration)

    def on_read_error(self, error, now):
        """Count the lost sample; after io_error_timeout of failures, report and set up again."""
        self.health.reject('io_error')
        self.read_backoff.failed(now)
        if self.failing_since is None:
            self.failing_since = now
        if now - self.failing_since >= self.io_error_timeout:
            self.ready = False
            self._report_fault(
                f'MPU-6050 on {self.bus_name} 0x{self.address:02X}: reads failing for '
                f'{now - self.failing_since:.2f} s ({error}); setting it up again'
            )

    def calibrate(self, angular_velocity):
        restarts = self.calibration.restarts
        if self.calibration.add(angular_velocity):
            offset = np.degrees(self.calibration.offset)
            self.health.record('gyro_offset_deg_s', ' '.join(f'{value:.3f}' for value in offset))
            self.get_logger().info(f'gyro zero-rate offset {np.round(offset, 3)} deg/s')
        elif self.calibration.restarts > restarts:
            self.get_logger().warning(
                f'robot moved during gyro calibration (std {np.degrees(self.calibration.spread)} deg/s); '
                'starting again: keep it still'
            )

    def publish(self, stamp, angular_velocity, acceleration):
        message = Imu()
        message.header.stamp = stamp.to_msg()
        message.header.frame_id = self.frame_id
        message.orientation_covariance[0] = -1.0
        message.angular_velocity.x, message.angular_velocity.y, message.angular_velocity.z = (
            float(value) for value in angular_velocity
        )
        message.linear_acceleration.x, message.linear_acceleration.y, message.linear_acceleration.z = (
            float(value) for value in acceleration
        )
        for index in (0, 4, 8):
            message.angular_velocity_covariance[index] = float(self.gyro_variance)
            message.linear_acceleration_covariance[index] = float(self.accel_variance)
        self.publisher.publish(message)
        self.published += 1
        self.health.record('published', self.published)

    _report_fault = report_fault

    def close(self):
        if self.bus is not None:
            self.bus.close()
            self.bus = None


def _non_negative(value):
    return isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0


def main(args=None):
    run_driver(ImuNode, 'imu_node', ImuNode.close, args)


if __name__ == '__main__':
    main()
