"""The full balance state [φ, θ, φ̇, θ̇] from IMU and wheel encoder samples.

θ and the gyro bias come from :class:`~balbot_estimator.tilt_kalman.TiltKalman`;
θ̇ = ω − b. The encoders sit in the body and measure the wheel *relative to
it*, ψ = φ − θ (REFERENCE §1; the hinge friction βm(φ̇ − θ̇) of eq. 22 is
exactly this), so φ = mean(ψ_left, ψ_right) + θ and φ̇ = mean(ψ̇) + θ̇, with
ψ̇ low-passed because differenced counts are coarse (one count at 200 Hz is
0.27 rad/s).

Re-synchronising the tilt: the filter trusts the gyro (the robot file's R
is large), so once its tilt is wrong it stays wrong for seconds, and a
wrong tilt at ``enable`` latches a fall at once. That happens when the
twin is reset (the body jumps from the ground to upright with no rotation
for the gyro to see), and on the robot when a fall saturates the gyro. The
estimator therefore low-passes the disagreement θ_acc − θ̂ with time
constant ``resync_time``; beyond ``resync_angle`` it re-initialises θ from
the accelerometer (keeping the bias) and counts it (``tilt_resyncs``).
While balancing, the wheel's acceleration bends θ_acc by up to tens of
degrees, but only for milliseconds at a torque reversal: the low-pass keeps
the disagreement to a few degrees (``tilt_disagreement_max`` in
diagnostics), far below the default 0.5 rad (29°).

Stamps: a sample stamped more than ``max_clock_offset`` from the node's
clock (ahead or behind) is rejected: one sample stamped 1000 s ahead once
became the newest stamp, and every real sample after it was "out of order"
for good. A stream whose samples all arrive out of order for
``resync_after`` seconds (a source restarted with an earlier clock) is
re-synchronised: its last stamp is forgotten and counted
(``stream_resyncs``), so it never stays mute. A sample stamped closer to the
stream's last one than ``min_sample_spacing`` is rejected
(``<stream>_too_frequent``): no sensor of the loop produces samples that
close, and a flood of plausible samples from a second writer (5.7 kHz once
toppled the twin with 97 % of them taken) then gets at most one sample in
per spacing into the filter.

Wheels: a rate beyond ``max_wheel_rate`` (the drive's no-load speed with a
margin) and an angle step larger than that rate allows since the last
sample are rejected: the encoder driver has such a check, and the estimator
does not trust its publisher to.

Every rejected sample is counted in a :class:`~balbot_model.health.Health`
under a named reason, and the estimator carries on. No state is produced
while calibrating or while the wheel data are stale: the controller then
times out and the motors stop.

The checks run on plain floats with :mod:`math`: on three-element vectors
numpy's per-call overhead, not the arithmetic, would be most of the cost of
a sample at 1 kHz.
"""

import math
from dataclasses import dataclass

import numpy as np

from balbot_model.gyro_calibration import GyroCalibration

MAX_RATE = math.radians(2000.0)  # the MPU-6050's widest range [rad/s]
MIN_ACCEL, MAX_ACCEL = 0.1 * 9.81, 8.0 * 9.81  # a tilt needs gravity to be seen [m/s²]
WHEEL_ANGLE_SLACK = 0.01  # rad beyond rate × dt a wheel step may take: quantisation, stamp jitter
CALIBRATION_MAX_STD = 0.05  # per-axis gyro std of a robot held still by hand at start-up [rad/s]


def all_finite(values):
    return all(math.isfinite(value) for value in values)


def mean(values):
    """Arithmetic mean, summed left to right as numpy does for short vectors."""
    return sum(values) / len(values)


@dataclass(frozen=True)
class BalanceState:
    """One estimate. Angles [rad], rates [rad/s], stamp [s]."""

    stamp: float
    phi: float
    theta: float
    phi_dot: float
    theta_dot: float
    bias: float
    covariance: np.ndarray  # P of the [θ, b] filter
    accel_tilt: float
    rates: np.ndarray  # bias-corrected gyro vector [rad/s]

    def vector(self):
        return np.array([self.phi, self.theta, self.phi_dot, self.theta_dot])


class BalanceStateEstimator:
    """IMU + encoders → :class:`BalanceState`.

    :param kalman: a :class:`~balbot_estimator.tilt_kalman.TiltKalman`.
    :param axes: an :class:`~balbot_model.imu_axes.ImuAxes`.
    :param health: where rejections are counted.
    :param calibration_samples: start-up gyro samples; 0 uses ``gyro_bias``.
    :param gyro_bias: pitch-rate bias when not calibrating [rad/s].
    :param max_sample_gap: an IMU gap longer than this restarts the filter [s].
    :param wheel_timeout: wheel data older than this (by stamp) are stale [s].
    :param wheel_rate_time_constant: low-pass on ψ̇ [s].
    :param resync_angle: low-passed |θ_acc − θ̂| beyond which θ restarts from θ_acc [rad]; 0 never.
    :param resync_time: time constant of that low-pass [s].
    :param max_clock_offset: |stamp − clock| beyond which a sample is rejected [s]; 0 never (a replay
        at another speed).
    :param resync_after: a stream rejected as out of order this long is re-synchronised [s].
    :param max_wheel_rate: largest plausible |wheel rate| [rad/s]; inf never.
    :param min_sample_spacing: a sample stamped closer than this to its stream's last one is rejected [s];
        0 never.
    """

    def __init__(self, kalman, axes, health, calibration_samples=100, gyro_bias=0.0, max_sample_gap=0.25,
                 wheel_timeout=0.1, wheel_rate_time_constant=0.02, resync_angle=0.5, resync_time=0.1,
                 max_clock_offset=0.5, resync_after=1.0, max_wheel_rate=math.inf, min_sample_spacing=0.0):
        self.kalman = kalman
        self.axes = axes
        self.health = health
        self.calibrator = (
            GyroCalibration(calibration_samples, CALIBRATION_MAX_STD) if calibration_samples > 0 else None
        )
        self.gyro_bias = gyro_bias
        self.max_sample_gap = max_sample_gap
        self.wheel_timeout = wheel_timeout
        self.wheel_rate_time_constant = wheel_rate_time_constant
        self.resync_angle = resync_angle
        self.resync_time = resync_time
        self.resyncs = 0
        self.max_clock_offset = max_clock_offset
        self.resync_after = resync_after
        self.max_wheel_rate = max_wheel_rate
        self.min_sample_spacing = min_sample_spacing
        self.stream_resyncs = 0
        self.refused_since = {}  # stream -> clock of the first of its current run of out-of-order samples
        self.disagreement_max = 0.0  # largest low-passed |θ_acc − θ̂| since the last read [rad]
        self.reset()

    def reset(self):
        """Forget everything; calibrate again if configured to."""
        self.last_imu_stamp = None
        self.last_wheel_stamp = None
        self.wheel_angle = None
        self.wheel_rate = 0.0
        self.rate_offsets = np.zeros(3)
        self.disagreement = 0.0  # low-passed θ_acc − θ̂ [rad]
        self.initialized = False
        if self.calibrator is not None:
            self.calibrator.reset()

    @property
    def calibrating(self):
        return self.calibrator is not None and not self.calibrator.done

    def on_wheels(self, stamp, angles, rates, now=None):
        """One encoder sample: relative wheel angles [rad] and rates [rad/s]; ``now``: the node's clock [s]."""
        if not (all_finite(angles) and all_finite(rates) and math.isfinite(stamp)):
            self.health.reject('wheels_not_finite')
            return
        if max(abs(value) for value in rates) > self.max_wheel_rate:
            self.health.reject('wheels_absurd_rate')
            return
        if not self.accept_stamp(stamp, self.last_wheel_stamp, 'wheels', now):
            return
        angle = float(mean(angles))
        if self.wheel_angle is not None:
            allowed = self.max_wheel_rate * (stamp - self.last_wheel_stamp) + WHEEL_ANGLE_SLACK
            if abs(angle - self.wheel_angle) > allowed:
                self.health.reject('wheels_angle_jump')
                return
        rate = float(mean(rates))
        if self.last_wheel_stamp is None:
            self.wheel_rate = rate
        else:
            blend = 1.0 - math.exp(-(stamp - self.last_wheel_stamp) / self.wheel_rate_time_constant)
            self.wheel_rate += blend * (rate - self.wheel_rate)
        self.last_wheel_stamp = stamp
        self.wheel_angle = angle

    def on_imu(self, stamp, rate, accel, now=None):
        """One IMU sample (gyro [rad/s], accelerometer [m/s²]); a state or None. ``now``: the node's clock [s]."""
        rate, accel = np.asarray(rate, dtype=float), np.asarray(accel, dtype=float)
        if not self.plausible_imu(stamp, rate, accel):
            return None
        if not self.accept_stamp(stamp, self.last_imu_stamp, 'imu', now):
            return None
        tilt = self.axes.accel_tilt(accel)
        if self.calibrating:
            self.last_imu_stamp = stamp
            if self.calibrator.add(rate, tilt):
                self.rate_offsets = self.calibrator.offset
                self.gyro_bias = self.axes.pitch_rate(self.calibrator.offset)
                self.start_filter(self.calibrator.tilt)
            return None
        if not self.initialized:
            self.rate_offsets[self.axes.pitch[0]] = self.axes.pitch[1] * self.gyro_bias
            self.start_filter(tilt)
            self.last_imu_stamp = stamp
            return None
        dt = stamp - self.last_imu_stamp
        self.last_imu_stamp = stamp
        if dt > self.max_sample_gap:
            self.health.reject('imu_gap')
            self.start_filter(tilt, keep_bias=True)
            return None
        pitch_rate = self.axes.pitch_rate(rate)
        self.kalman.step(dt, pitch_rate, tilt)
        self.check_agreement(dt, tilt)
        return self.compose(stamp, pitch_rate, tilt, rate)

    def start_filter(self, tilt, keep_bias=False):
        bias = self.kalman.bias if keep_bias else self.gyro_bias
        self.kalman.initialize(tilt, bias, bias_variance=self.kalman.process_variance[1, 1] * 100.0)
        self.disagreement = 0.0
        self.initialized = True

    def check_agreement(self, dt, tilt):
        """Re-initialise θ from θ_acc when they have disagreed for long (module docstring)."""
        blend = 1.0 - math.exp(-dt / self.resync_time)
        self.disagreement += blend * (tilt - self.kalman.angle - self.disagreement)
        magnitude = abs(self.disagreement)
        if magnitude > self.disagreement_max:
            self.disagreement_max = magnitude
        if self.resync_angle > 0.0 and magnitude > self.resync_angle:
            self.resyncs += 1
            self.start_filter(tilt, keep_bias=True)

    def take_disagreement_max(self):
        """The largest low-passed disagreement since the last call [rad], then start over."""
        value, self.disagreement_max = self.disagreement_max, 0.0
        return value

    def compose(self, stamp, pitch_rate, tilt, rate):
        """φ = ψ + θ (REFERENCE §1) once the wheels are fresh."""
        if self.wheel_angle is None or abs(stamp - self.last_wheel_stamp) > self.wheel_timeout:
            self.health.reject('wheels_stale')
            return None
        theta = self.kalman.angle
        theta_dot = pitch_rate - self.kalman.bias
        corrected = rate - self.rate_offsets
        corrected[self.axes.pitch[0]] = self.axes.pitch[1] * theta_dot
        return BalanceState(
            stamp=stamp,
            phi=self.wheel_angle + theta,
            theta=theta,
            phi_dot=self.wheel_rate + theta_dot,
            theta_dot=theta_dot,
            bias=self.kalman.bias,
            covariance=self.kalman.covariance,
            accel_tilt=tilt,
            rates=corrected,
        )

    def plausible_imu(self, stamp, rate, accel):
        rate, accel = rate.tolist(), accel.tolist()
        if not (math.isfinite(stamp) and all_finite(rate) and all_finite(accel)):
            self.health.reject('imu_not_finite')
            return False
        if max(abs(value) for value in rate) > MAX_RATE:
            self.health.reject('imu_absurd_rate')
            return False
        if not MIN_ACCEL <= math.hypot(*accel) <= MAX_ACCEL:
            self.health.reject('imu_absurd_accel')
            return False
        return True

    def accept_stamp(self, stamp, previous, source, now=None):
        if now is not None and self.max_clock_offset > 0.0 and abs(stamp - now) > self.max_clock_offset:
            self.health.reject(f'{source}_stamp_future' if stamp > now else f'{source}_stamp_stale')
            return False
        if previous is None or stamp > previous:
            self.refused_since.pop(source, None)
            if previous is not None and stamp - previous < self.min_sample_spacing:
                self.health.reject(f'{source}_too_frequent')
                return False
            return True
        self.health.reject(f'{source}_duplicate_stamp' if stamp == previous else f'{source}_out_of_order')
        if now is not None:
            first = self.refused_since.setdefault(source, now)
            if now - first > self.resync_after:
                self.resync_stream(source)
                return True
        return False

    def resync_stream(self, source):
        """Forget a stream's last stamp after it was refused as out of order for ``resync_after``."""
        self.stream_resyncs += 1
        self.refused_since.pop(source, None)
        if source == 'imu':
            self.last_imu_stamp = None
            self.initialized = False  # the filter restarts from the accelerometer, keeping the bias
            self.gyro_bias = self.kalman.bias
        else:
            self.last_wheel_stamp = None
            self.wheel_angle = None
