"""Sensor models of the twin: MPU-6050-class IMU and the wheel encoders.

Statistics default to the paper's (§6.1, A.2), from the parameter set:

- accelerometer: specific force at the IMU's mounting point (gravity plus the
  point's linear acceleration), with white noise of σ = g·sqrt(accel angle
  variance) per axis, so the accelerometer tilt has the paper's variance;
- gyro: true pitch rate plus a zero-rate offset, a drift growing at
  ``gyro_drift_rate``, and white noise;
- encoders: the wheel angle relative to the body, ψ = φ − θ, quantized to
  counts_per_motor_rev × gear_ratio counts per wheel turn; the rate is the
  difference of successive quantized angles, as a counter board gives it.

Axes are REP-103 body axes of ``imu_link`` (x forward, y left, z up).
"""

import math

import numpy as np

from balbot_model.dynamics import PHI, PHI_DOT, THETA, THETA_DOT


class ImuModel:
    """Noisy IMU readings from the true state and its accelerations.

    :param sensors: :class:`~balbot_model.params.SensorParameters`.
    :param wheel_radius: R [m]. :param gravity: g [m/s²].
    :param rng: ``numpy.random.Generator`` (seeded by the node).
    """

    def __init__(self, sensors, wheel_radius, gravity, rng):
        self.sensors = sensors
        self.wheel_radius = wheel_radius
        self.gravity = gravity
        self.rng = rng
        self.accel_noise_std = gravity * math.sqrt(sensors.accel_angle_variance)

    def specific_force(self, state, accelerations):
        """Noise-free accelerometer reading in the body frame [m/s²]."""
        theta, theta_dot = state[THETA], state[THETA_DOT]
        phi_ddot, theta_ddot = accelerations
        height = self.sensors.imu_height
        # World-frame acceleration of the IMU at x = Rφ + h sinθ, z = R + h cosθ.
        sin, cos = math.sin(theta), math.cos(theta)
        accel_x = self.wheel_radius * phi_ddot + height * (theta_ddot * cos - theta_dot**2 * sin)
        accel_z = -height * (theta_ddot * sin + theta_dot**2 * cos)
        force_x, force_z = accel_x, accel_z + self.gravity
        return np.array([
            math.cos(theta) * force_x - math.sin(theta) * force_z,
            0.0,
            math.sin(theta) * force_x + math.cos(theta) * force_z,
        ])

    def gyro_offset(self, time):
        """Pitch-axis zero-rate offset at simulated ``time`` [rad/s]."""
        return self.sensors.gyro_rate_offset + self.sensors.gyro_drift_rate * time

    def read(self, state, accelerations, time):
        """(angular velocity [rad/s], linear acceleration [m/s²]), both noisy."""
        rate = np.array([0.0, state[THETA_DOT] + self.gyro_offset(time), 0.0])
        rate += self.rng.normal(0.0, self.sensors.gyro_noise_std, 3)
        accel = self.specific_force(state, accelerations) + self.rng.normal(0.0, self.accel_noise_std, 3)
        return rate, accel


class EncoderModel:
    """Quantized wheel angle relative to the body, and its differenced rate.

    :param counts_per_wheel_rev: encoder counts per wheel turn [-].
    """

    def __init__(self, counts_per_wheel_rev):
        self.radians_per_count = 2.0 * math.pi / counts_per_wheel_rev
        self.previous = None

    def counts(self, state):
        """Whole counts of ψ = φ − θ."""
        return math.floor((state[PHI] - state[THETA]) / self.radians_per_count)

    def read(self, state, time):
        """(angle [rad], rate [rad/s]) as an encoder board reports them."""
        angle = self.counts(state) * self.radians_per_count
        if self.previous is None or time <= self.previous[0]:
            rate = state[PHI_DOT] - state[THETA_DOT]
        else:
            rate = (angle - self.previous[1]) / (time - self.previous[0])
        self.previous = (time, angle)
        return angle, rate

    def reset(self):
        self.previous = None
