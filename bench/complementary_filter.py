"""imu_tools' complementary filter, reduced to pitch: the peer bench_estimator compares against.

Follows Valenti, Dryanovski and Xiao's filter as imu_tools implements it
(``imu_complementary_filter/src/complementary_filter.cpp``), without the
magnetometer, for rotations about the body's y axis only:

* the state is the quaternion of the world frame seen from the body,
  q = (cos β/2, 0, sin β/2, 0) with β = −θ, held here as its two non-zero
  components (q0, q2);
* prediction: first-order quaternion integration of the bias-corrected gyro,
  then normalization;
* correction: the accelerometer, rotated into the world frame by the
  predicted quaternion, gives the delta quaternion to true gravity; it is
  scaled by the gain with slerp (or lerp when the delta is close to
  identity, dq0 > 0.9) and applied, then normalized;
* adaptive gain: the gain falls linearly from gain_acc to 0 as the
  acceleration magnitude's relative error to g grows from 0.1 to 0.2;
* bias estimation: in a steady state (|‖a‖ − g| ≤ 0.1 m/s², every gyro axis
  changed by ≤ 0.01 rad/s since the last sample and within 0.2 rad/s of its
  bias) each axis' bias moves towards the reading by bias_alpha;
* the first sample only initializes the orientation from the accelerometer.

"Pitch only": the correction uses the accelerometer's x and z components
(as :class:`balbot_model.imu_axes.ImuAxes` does), while the adaptive gain
and the steady-state check use the full vectors, as the 3-D filter does.
Defaults are imu_tools' ROS node's: gain_acc 0.01, bias_alpha 0.01, bias
estimation and adaptive gain on. REP-103 axes: x forward, z up, pitch θ
about +y, positive when the top leans forward.
"""

import math

GRAVITY = 9.81  # imu_tools' kGravity [m/s²]
ACCELERATION_THRESHOLD = 0.1  # steady state: |‖a‖ − g| [m/s²]
DELTA_RATE_THRESHOLD = 0.01  # steady state: change of each gyro axis per sample [rad/s]
RATE_THRESHOLD = 0.2  # steady state: each gyro axis minus its bias [rad/s]
SLERP_THRESHOLD = 0.9  # below this dq0, scale the correction by slerp, above it by lerp


def normalized(a, b):
    norm = math.hypot(a, b)
    return a / norm, b / norm


class PitchComplementaryFilter:
    """Pitch θ [rad] from gyro [rad/s] and accelerometer [m/s²] samples.

    :param gain_acc: accelerometer correction gain per sample [-], 0..1.
    :param bias_alpha: bias update gain per steady sample [-], 0..1.
    :param do_bias_estimation: estimate the gyro bias in steady states.
    :param do_adaptive_gain: lower the gain when ‖a‖ is far from g.
    """

    def __init__(self, gain_acc=0.01, bias_alpha=0.01, do_bias_estimation=True, do_adaptive_gain=True):
        if not (0.0 <= gain_acc <= 1.0 and 0.0 <= bias_alpha <= 1.0):
            raise ValueError(f'gain_acc and bias_alpha must be within [0, 1], got {gain_acc}, {bias_alpha}')
        self.gain_acc = gain_acc
        self.bias_alpha = bias_alpha
        self.do_bias_estimation = do_bias_estimation
        self.do_adaptive_gain = do_adaptive_gain
        self.q0, self.q2 = 1.0, 0.0
        self.bias = [0.0, 0.0, 0.0]
        self.previous_rate = [0.0, 0.0, 0.0]
        self.initialized = False
        self.steady = False

    @property
    def pitch(self):
        """θ [rad]: the state is the world seen from the body, so θ = −β."""
        return -2.0 * math.atan2(self.q2, self.q0)

    def update(self, rate, accel, dt):
        """One sample: gyro (x, y, z) [rad/s], accelerometer (x, y, z) [m/s²], dt [s] since the last."""
        if not self.initialized:
            self.q0, self.q2 = self.measurement(accel)
            self.initialized = True
            return self.pitch
        if self.do_bias_estimation:
            self.update_bias(rate, accel)
        p0, p2 = self.prediction(rate[1] - self.bias[1], dt)
        d0, d2 = self.accel_correction(accel, p0, p2)
        gain = self.adaptive_gain(accel) if self.do_adaptive_gain else self.gain_acc
        d0, d2 = self.scaled(gain, d0, d2)
        self.q0, self.q2 = normalized(p0 * d0 - p2 * d2, p0 * d2 + p2 * d0)  # q_pred ⊗ dq
        return self.pitch

    @staticmethod
    def measurement(accel):
        """The orientation the accelerometer alone gives: β = atan2(ax, az) as (cos β/2, sin β/2).

        For az ≥ 0 this is imu_tools' getMeasurement, q0 = √((az + 1)/2), q2 = ax/(2 q0).
        """
        half = 0.5 * math.atan2(accel[0], accel[2])
        return math.cos(half), math.sin(half)

    def update_bias(self, rate, accel):
        self.steady = self.steady_state(rate, accel)
        if self.steady:
            self.bias = [b + self.bias_alpha * (w - b) for w, b in zip(rate, self.bias, strict=True)]
        self.previous_rate = list(rate)

    def steady_state(self, rate, accel):
        if abs(math.hypot(*accel) - GRAVITY) > ACCELERATION_THRESHOLD:
            return False
        if any(abs(w - previous) > DELTA_RATE_THRESHOLD for w, previous in zip(rate, self.previous_rate, strict=True)):
            return False
        return all(abs(w - b) <= RATE_THRESHOLD for w, b in zip(rate, self.bias, strict=True))

    def prediction(self, pitch_rate, dt):
        """q + ½ dt Ω(ω) q for a rotation about y, normalized."""
        return normalized(self.q0 + 0.5 * dt * pitch_rate * self.q2, self.q2 - 0.5 * dt * pitch_rate * self.q0)

    @staticmethod
    def accel_correction(accel, p0, p2):
        """Delta quaternion from the predicted gravity to the measured one."""
        ax, az = normalized(accel[0], accel[2])
        gx = (p0 * p0 - p2 * p2) * ax - 2.0 * p0 * p2 * az
        gz = 2.0 * p0 * p2 * ax + (p0 * p0 - p2 * p2) * az
        d0 = math.sqrt((gz + 1.0) * 0.5)
        return d0, gx / (2.0 * d0)

    def adaptive_gain(self, accel):
        error = abs(math.hypot(*accel) - GRAVITY) / GRAVITY
        low, high = 0.1, 0.2
        if error < low:
            return self.gain_acc
        if error < high:
            return self.gain_acc * (high - error) / (high - low)
        return 0.0

    @staticmethod
    def scaled(gain, d0, d2):
        """(1 − gain)·identity + gain·dq, by slerp far from identity, lerp near it; normalized."""
        if d0 <= SLERP_THRESHOLD:
            angle = math.acos(d0)
            a, b = math.sin(angle * (1.0 - gain)) / math.sin(angle), math.sin(angle * gain) / math.sin(angle)
            return normalized(a + b * d0, b * d2)
        return normalized((1.0 - gain) + gain * d0, gain * d2)
