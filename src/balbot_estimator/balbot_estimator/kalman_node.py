"""kalman_node: ``imu/data_raw`` + ``joint_states`` → ``state`` and ``imu/data``.

A thin adapter around :class:`~balbot_estimator.balance_state.BalanceStateEstimator`.
``state`` carries names ``[wheel, pitch]``, position [φ, θ], velocity [φ̇, θ̇]
and the stamp of the IMU sample it came from. ``imu/data`` is REP-145
filtered: the pitch as orientation (roll and yaw are not estimated and get a
variance of π²), its variance P[0,0] at orientation_covariance[4], the
bias-corrected rates with the bias variance P[1,1] at
angular_velocity_covariance[4]. ``imu/data`` is built only while someone
subscribes to it.

Both inputs arrive as CDR bytes decoded by rosbags
(:mod:`balbot_node.cdr_input`: about 56 µs less CPU per IMU sample than
rclpy's conversion, 17 µs per JointState); bytes that do not decode are
counted as ``imu_undecodable`` and ``wheels_undecodable``, messages longer than any
sample as ``imu_oversize`` and ``wheels_oversize``, undecoded.

An input silent for longer than ``max_sample_gap`` is named: an ERROR
"no imu/data_raw for 0.31 s" once it was heard (a WARN while it is awaited
after start-up), logged once and published at once, not at the next
second's diagnostics (:mod:`balbot_model.input_silence`). A ``state``
publish that the middleware held longer than a control period is counted
and logged (``publish_stalls``, ``longest_publish``:
:mod:`balbot_node.timed_publish`), as lqr_node counts its torques'.

All parameters are read at start-up only (read-only; a run-time change is
refused with that reason). ``resync_angle`` and ``resync_time`` re-initialise
the tilt from the accelerometer when the two have disagreed for long, as
after ``sim/reset`` (:mod:`balbot_estimator.balance_state`).
"""

import math
import time

from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from balbot_estimator.balance_state import BalanceStateEstimator
from balbot_estimator.tilt_kalman import TiltKalman
from balbot_model import interface, params
from balbot_model.health import ERROR, WARN, Health
from balbot_model.imu_axes import ImuAxes
from balbot_model.input_silence import InputSilence
from balbot_model.interface import STATE_JOINTS, WHEEL_JOINTS, joint_values
from balbot_model.motor import GearedMotor
from balbot_node.cdr_input import create_cdr_subscription
from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.parameters import declare_parameter
from balbot_node.qos import SENSOR_DATA, SENSOR_STREAM
from balbot_node.runtime import run_node
from balbot_node.scheduling import declare_realtime
from balbot_node.timed_publish import TimedPublisher
from balbot_node.writer_watch import WriterWatch

UNESTIMATED_VARIANCE = math.pi**2
FRAME_TEMPLATES = 8  # output templates kept, one per IMU frame_id seen last


def stamp_seconds(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class KalmanNode(Node):
    def __init__(self):
        super().__init__('kalman_node')
        def declare(name, default, description, unit='', low=None, high=None):
            return declare_parameter(self, name, default, description, unit, low, high)

        robot = params.load(declare('parameter_set', 'mr_struggles_v1_1',
                                    'shipped parameter set name or path to a parameter YAML'))
        estimator = robot.estimator
        q_angle = declare('angle_process_variance', estimator.angle_process_variance,
                          'Q_alpha of eq. 45, per 5 ms', 'rad^2', 1e-15, 1.0)
        q_bias = declare('bias_process_variance', estimator.bias_process_variance,
                         'Q_bias of eq. 45, per 5 ms', '(rad/s)^2', 1e-15, 1.0)
        r_angle = declare('angle_measurement_variance', estimator.angle_measurement_variance,
                          'R of eq. 44: accelerometer tilt variance', 'rad^2', 1e-12, 10.0)
        samples = declare('calibration_samples', 100, 'gyro samples averaged at start-up; 0 uses gyro_bias', '',
                          0, 100_000)
        gyro_bias = declare('gyro_bias', 0.0, 'pitch-rate bias when calibration_samples is 0', 'rad/s', -1.0, 1.0)
        axes = ImuAxes(
            declare('imu_forward_axis', '+x', 'IMU axis pointing forward, signed: +x, -y, ...'),
            declare('imu_up_axis', '+z', 'IMU axis pointing up, signed'),
            declare('imu_pitch_axis', '+y', 'IMU axis of the pitch rotation, signed'),
        )
        self.health = Health()
        max_sample_gap = declare('max_sample_gap', 0.25, 'an IMU gap longer than this restarts the filter; an '
                                 'input silent this long is reported', 's', 0.001, 10.0)
        self.estimator = BalanceStateEstimator(
            TiltKalman(q_angle, q_bias, r_angle, robot.controller.control_period),
            axes,
            self.health,
            calibration_samples=samples,
            gyro_bias=gyro_bias,
            max_sample_gap=max_sample_gap,
            wheel_timeout=declare('wheel_timeout', 0.1, 'wheel data older than this (by stamp) are stale', 's',
                                  0.001, 10.0),
            wheel_rate_time_constant=declare('wheel_rate_time_constant', 0.02, 'low-pass on the wheel rate', 's',
                                             0.0001, 10.0),
            resync_angle=declare('resync_angle', 0.5, 'low-passed accelerometer/estimate disagreement that '
                                 're-initialises the tilt; 0 never', 'rad', 0.0, math.pi),
            resync_time=declare('resync_time', 0.1, 'time constant of that low-pass', 's', 0.001, 10.0),
            max_clock_offset=declare('max_clock_offset', 0.5, '|stamp - node clock| beyond which a sample is '
                                     'rejected; 0 never (a replay at another speed)', 's', 0.0, 1e6),
            resync_after=declare('resync_after', 1.0, 'a stream refused as out of order this long is '
                                 're-synchronised', 's', 0.01, 60.0),
            max_wheel_rate=declare('max_wheel_rate', 2.0 * GearedMotor(robot.motor).no_load_speed(
                robot.drive.battery_voltage), 'largest plausible wheel rate (2x no-load speed)', 'rad/s', 0.1, 1e4),
            # Half the loop's period: the sensors sample at the loop's rate (the encoders slower), so
            # anything closer is a second writer's (balbot_model.topic_writers). A faster twin sets it.
            min_sample_spacing=declare('min_sample_spacing', 0.5 * robot.controller.control_period,
                                       'a sample stamped closer than this to its stream\'s last one is rejected; '
                                       '0 never', 's', 0.0, 1.0),
        )
        declare_realtime(self, self.health)
        self.published = 0
        self.reported_stream_resyncs = 0
        self.frame_templates = {}  # frame_id -> (state, imu/data) templates, oldest first

        self.state_pub = self.create_publisher(JointState, interface.TOPIC_STATE, SENSOR_DATA)
        self.state_out = TimedPublisher(self.state_pub, robot.controller.control_period, self.get_logger())
        self.imu_pub = self.create_publisher(Imu, interface.TOPIC_IMU_FILTERED, SENSOR_DATA)
        create_cdr_subscription(self, Imu, interface.TOPIC_IMU_RAW, self.on_imu, SENSOR_STREAM,
                                lambda reason: self.health.reject(f'imu_{reason}'))
        create_cdr_subscription(self, JointState, interface.TOPIC_JOINT_STATES, self.on_joints, SENSOR_STREAM,
                                lambda reason: self.health.reject(f'wheels_{reason}'))
        self.create_service(Trigger, interface.SERVICE_ESTIMATOR_RESET, self.on_reset)
        self.writers = WriterWatch(self, self.health, [interface.TOPIC_IMU_RAW, interface.TOPIC_JOINT_STATES])
        self.silence = InputSilence([interface.TOPIC_IMU_RAW, interface.TOPIC_JOINT_STATES], max_sample_gap,
                                    time.monotonic())
        self.silence_timer = self.create_timer(max_sample_gap / 4.0, self.check_inputs)
        self.diagnostics = DiagnosticsPublisher(self, self.health, f'{self.get_name()}: estimator',
                                                interface.HARDWARE_ESTIMATOR, self.refresh_diagnostics)

    def templates(self, frame_id):
        """``(state, imu/data)`` templates for IMU samples in ``frame_id`` (balbot_node.cdr_output).

        Built once per frame (2.6 ms) and kept: a sample then writes only its numbers into the bytes. A
        driver keeps its frame, so there is one; a publisher cycling through frames costs a build per new
        frame beyond the last ``FRAME_TEMPLATES`` ones, never more than that.
        """
        if frame_id not in self.frame_templates:
            if len(self.frame_templates) >= FRAME_TEMPLATES:
                del self.frame_templates[next(iter(self.frame_templates))]  # the oldest
            state = JointState(name=list(STATE_JOINTS), position=[0.0, 0.0], velocity=[0.0, 0.0])
            state.header.frame_id = frame_id
            imu = Imu()
            imu.header.frame_id = frame_id
            self.frame_templates[frame_id] = (
                CdrTemplate(state, [*STAMP_FIELDS, 'position', 'velocity']),
                CdrTemplate(imu, [*STAMP_FIELDS, 'orientation.y', 'orientation.w', 'orientation_covariance',
                                  'angular_velocity.x', 'angular_velocity.y', 'angular_velocity.z',
                                  'angular_velocity_covariance', 'linear_acceleration.x', 'linear_acceleration.y',
                                  'linear_acceleration.z', 'linear_acceleration_covariance']),
            )
        return self.frame_templates[frame_id]

    def on_joints(self, message):
        self.silence.heard(interface.TOPIC_JOINT_STATES, time.monotonic())
        wheels = joint_values(message, WHEEL_JOINTS, 'position', 'velocity')
        if wheels is None:
            self.health.reject('wheels_names')
            return
        self.estimator.on_wheels(stamp_seconds(message.header), *wheels, self.now())

    def on_imu(self, message):
        """One IMU sample, decoded from CDR or an rclpy Imu (the same field names)."""
        self.silence.heard(interface.TOPIC_IMU_RAW, time.monotonic())
        rate = (message.angular_velocity.x, message.angular_velocity.y, message.angular_velocity.z)
        accel = (message.linear_acceleration.x, message.linear_acceleration.y, message.linear_acceleration.z)
        estimate = self.estimator.on_imu(stamp_seconds(message.header), rate, accel, self.now())
        if estimate is None:
            return
        state_cdr, imu_cdr = self.templates(message.header.frame_id)
        stamp = message.header.stamp
        self.state_out.publish(state_cdr.pack(stamp.sec, stamp.nanosec, (estimate.phi, estimate.theta),
                                              (estimate.phi_dot, estimate.theta_dot)))
        if self.imu_pub.get_subscription_count() > 0:
            self.imu_pub.publish(self.filtered_imu(imu_cdr, message, estimate))
        self.published += 1

    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    @staticmethod
    def filtered_imu(imu_cdr, raw, estimate):
        """REP-145 ``imu/data`` for the sample ``raw`` (module docstring), as bytes."""
        pitch_variance, bias_variance = estimate.covariance[0, 0], estimate.covariance[1, 1]
        orientation_covariance = (UNESTIMATED_VARIANCE, 0.0, 0.0, 0.0, pitch_variance, 0.0, 0.0, 0.0,
                                  UNESTIMATED_VARIANCE)
        rate_covariance = list(raw.angular_velocity_covariance)
        rate_covariance[4] = bias_variance
        acceleration = raw.linear_acceleration
        stamp = raw.header.stamp
        return imu_cdr.pack(
            stamp.sec, stamp.nanosec, math.sin(estimate.theta / 2.0), math.cos(estimate.theta / 2.0),
            orientation_covariance, *estimate.rates.tolist(), rate_covariance,
            acceleration.x, acceleration.y, acceleration.z, raw.linear_acceleration_covariance)

    def check_inputs(self):
        """Name an input that went silent, or came back, once, and publish the diagnostics at once."""
        now = time.monotonic()
        newly, back = self.silence.check(now)
        for name in newly:
            self.get_logger().error(f'{self.silence.describe(name, now)}: no state')
        for name in back:
            self.get_logger().info(f'{name} is back')
        lost, awaited = self.silence.lost(), self.silence.awaited()
        self.health.set_alarm('inputs', '; '.join(self.silence.describe(n, now) for n in lost) or None, ERROR)
        self.health.set_alarm('awaited', '; '.join(self.silence.describe(n, now) for n in awaited) or None, WARN)
        if newly or back:
            self.diagnostics.publish()

    def on_reset(self, request, response):
        self.estimator.reset()
        response.success = True
        response.message = 'estimator reset' + (', calibrating the gyro' if self.estimator.calibrating else '')
        return response

    def refresh_diagnostics(self):
        resyncs = self.estimator.stream_resyncs
        if resyncs > self.reported_stream_resyncs:
            self.health.set_fault(f'{resyncs - self.reported_stream_resyncs} input stream(s) re-synchronised after '
                                  f'{self.estimator.resync_after} s of out-of-order stamps', ERROR)
            self.get_logger().error(self.health.fault)
            self.reported_stream_resyncs = resyncs
        elif self.estimator.calibrating:
            self.health.set_fault('calibrating the gyro: hold the robot still', WARN)
        elif self.health.fault is not None:
            self.health.clear_fault()
        self.health.record('stream_resyncs', resyncs)
        self.health.record(interface.KEY_CALIBRATING, self.estimator.calibrating)
        self.health.record('states_published', self.published)
        self.state_out.record(self.health)
        self.health.record('tilt_resyncs', self.estimator.resyncs)
        self.health.record('tilt_disagreement_max', self.estimator.take_disagreement_max())
        self.health.record('gyro_bias', self.estimator.kalman.bias)
        self.health.record('pitch_variance', float(self.estimator.kalman.covariance[0, 0]))
        if self.estimator.calibrator is not None:
            self.health.record('calibration_restarts', self.estimator.calibrator.restarts)


def main(args=None):
    run_node('kalman_node', KalmanNode, args)


if __name__ == '__main__':
    main()
