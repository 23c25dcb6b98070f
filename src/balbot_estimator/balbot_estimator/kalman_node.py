"""kalman_node: ``imu/data_raw`` + ``joint_states`` → ``state`` and ``imu/data``.

A thin adapter around :class:`~balbot_estimator.balance_state.BalanceStateEstimator`.
``state`` carries names ``[wheel, pitch]``, position [φ, θ], velocity [φ̇, θ̇]
and the stamp of the IMU sample it came from. ``imu/data`` is REP-145
filtered: the pitch as orientation (roll and yaw are not estimated and get a
variance of π²), its variance P[0,0] at orientation_covariance[4], the
bias-corrected rates with the bias variance P[1,1] at
angular_velocity_covariance[4]. ``imu/data`` is built only while someone
subscribes to it.
"""

import math
import sys

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from balbot_estimator.balance_state import BalanceStateEstimator
from balbot_estimator.imu_axes import ImuAxes
from balbot_estimator.tilt_kalman import TiltKalman
from balbot_model import params
from balbot_model.health import WARN, Health, to_diagnostic_status
from balbot_model.interface import STATE_JOINTS, WHEEL_JOINTS
from balbot_model.shutdown import spin_until_stopped, stop_on_signals

UNESTIMATED_VARIANCE = math.pi**2


def stamp_seconds(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class KalmanNode(Node):
    def __init__(self):
        super().__init__('kalman_node')
        robot = params.load(self.declare_parameter('parameter_set', 'mr_struggles_v1_1').value)
        estimator = robot.estimator
        q_angle = self.declare_parameter('angle_process_variance', estimator.angle_process_variance).value
        q_bias = self.declare_parameter('bias_process_variance', estimator.bias_process_variance).value
        r_angle = self.declare_parameter('angle_measurement_variance', estimator.angle_measurement_variance).value
        samples = self.declare_parameter('calibration_samples', 100).value
        gyro_bias = self.declare_parameter('gyro_bias', 0.0).value
        axes = ImuAxes(
            self.declare_parameter('imu_forward_axis', '+x').value,
            self.declare_parameter('imu_up_axis', '+z').value,
            self.declare_parameter('imu_pitch_axis', '+y').value,
        )
        if not (q_angle > 0.0 and q_bias > 0.0 and r_angle > 0.0) or samples < 0:
            raise ValueError(f'kalman_node: variances must be > 0 and calibration_samples >= 0, got Q = '
                             f'({q_angle}, {q_bias}), R = {r_angle}, calibration_samples = {samples}')
        self.health = Health()
        self.estimator = BalanceStateEstimator(
            TiltKalman(q_angle, q_bias, r_angle, robot.controller.control_period),
            axes,
            self.health,
            calibration_samples=samples,
            gyro_bias=gyro_bias,
            max_sample_gap=self.declare_parameter('max_sample_gap', 0.25).value,
            wheel_timeout=self.declare_parameter('wheel_timeout', 0.1).value,
            wheel_rate_time_constant=self.declare_parameter('wheel_rate_time_constant', 0.02).value,
        )
        self.published = 0
        self.prepare_messages()

        self.state_pub = self.create_publisher(JointState, 'state', qos_profile_sensor_data)
        self.imu_pub = self.create_publisher(Imu, 'imu/data', qos_profile_sensor_data)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(Imu, 'imu/data_raw', self.on_imu, qos_profile_sensor_data)
        self.create_subscription(JointState, 'joint_states', self.on_joints, qos_profile_sensor_data)
        self.create_service(Trigger, 'reset', self.on_reset)
        self.create_timer(1.0, self.publish_diagnostics)

    def prepare_messages(self):
        """The outgoing messages, built once: a sample only fills in what changes."""
        self.state_message = JointState(name=list(STATE_JOINTS))
        self.imu_message = Imu()
        self.imu_message.orientation_covariance[0] = UNESTIMATED_VARIANCE
        self.imu_message.orientation_covariance[8] = UNESTIMATED_VARIANCE

    def on_joints(self, message):
        positions = dict(zip(message.name, message.position, strict=False))
        velocities = dict(zip(message.name, message.velocity, strict=False))
        if not all(joint in positions and joint in velocities for joint in WHEEL_JOINTS):
            self.health.reject('wheels_names')
            return
        self.estimator.on_wheels(
            stamp_seconds(message.header),
            [positions[joint] for joint in WHEEL_JOINTS],
            [velocities[joint] for joint in WHEEL_JOINTS],
        )

    def on_imu(self, message):
        rate = (message.angular_velocity.x, message.angular_velocity.y, message.angular_velocity.z)
        accel = (message.linear_acceleration.x, message.linear_acceleration.y, message.linear_acceleration.z)
        estimate = self.estimator.on_imu(stamp_seconds(message.header), rate, accel)
        if estimate is None:
            return
        state = self.state_message
        state.header = message.header
        state.position = [estimate.phi, estimate.theta]
        state.velocity = [estimate.phi_dot, estimate.theta_dot]
        self.state_pub.publish(state)
        if self.imu_pub.get_subscription_count() > 0:
            self.imu_pub.publish(self.filtered_imu(message, estimate))
        self.published += 1

    def filtered_imu(self, raw, estimate):
        imu = self.imu_message
        imu.header = raw.header
        imu.orientation.y = math.sin(estimate.theta / 2.0)
        imu.orientation.w = math.cos(estimate.theta / 2.0)
        imu.orientation_covariance[4] = estimate.covariance[0, 0]
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = estimate.rates.tolist()
        imu.angular_velocity_covariance[:] = raw.angular_velocity_covariance
        imu.angular_velocity_covariance[4] = estimate.covariance[1, 1]
        imu.linear_acceleration = raw.linear_acceleration
        imu.linear_acceleration_covariance = raw.linear_acceleration_covariance
        return imu

    def on_reset(self, request, response):
        self.estimator.reset()
        response.success = True
        response.message = 'estimator reset' + (', calibrating the gyro' if self.estimator.calibrating else '')
        return response

    def publish_diagnostics(self):
        if self.estimator.calibrating:
            self.health.set_fault('calibrating the gyro: hold the robot still', WARN)
        elif self.health.fault is not None:
            self.health.clear_fault()
        self.health.record('states_published', self.published)
        self.health.record('gyro_bias', self.estimator.kalman.bias)
        self.health.record('pitch_variance', float(self.estimator.kalman.covariance[0, 0]))
        if self.estimator.calibrator is not None:
            self.health.record('calibration_restarts', self.estimator.calibrator.restarts)
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [to_diagnostic_status(self.health, f'{self.get_name()}: estimator', 'balbot_estimator')]
        self.diagnostics_pub.publish(array)


def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop_on_signals()
    try:
        spin_until_stopped(EventsExecutor(), KalmanNode(), rclpy.ok)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as error:  # a bad parameter or parameter file
        sys.exit(f'kalman_node: {error}')
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
