"""Two-state discrete Kalman filter for tilt and gyro bias (§6.2, eq. 37-45).

State x = [θ, b]: body pitch [rad] and the gyro's pitch-rate bias [rad/s].
The gyro rate ω is the input (eq. 37) and the accelerometer tilt the
measurement (eq. 39), as the paper does after Sabatini [3]::

    x_k|k-1 = F x + B ω,   F = [[1, -dt], [0, 1]],   B = [dt, 0]ᵀ
    z = θ_acc,  H = [1, 0],  R (eq. 44),  Q = diag(Q_α, Q_bias) (eq. 45)

The paper's Q is per 5 ms step; we scale it by dt / nominal_period so the
filter means the same at any sample rate. filterpy does the algebra; its
innovation covariance S is 1×1 here, so it is inverted as 1 / S through
filterpy's ``inv`` hook (numpy.linalg.inv on a 1×1 matrix computes the same
quotient, at ten times the cost).
"""

import numpy as np
from filterpy.kalman import KalmanFilter

H = np.array([[1.0, 0.0]])


def scalar_inverse(matrix):
    """Inverse of a 1×1 matrix."""
    return 1.0 / matrix


class TiltKalman:
    """The [θ, b] filter.

    :param angle_process_variance: Q_α per nominal period [rad²].
    :param bias_process_variance: Q_bias per nominal period [(rad/s)²].
    :param angle_measurement_variance: R [rad²].
    :param nominal_period: the period Q is given for [s] (A.2: 5 ms).
    """

    def __init__(self, angle_process_variance, bias_process_variance, angle_measurement_variance, nominal_period):
        self.process_variance = np.diag([angle_process_variance, bias_process_variance])
        self.nominal_period = nominal_period
        self.filter = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        self.filter.H = H
        self.filter.R = np.array([[angle_measurement_variance]])
        self.filter.inv = scalar_inverse
        self.transition = np.eye(2)  # F, its -dt entry set per step
        self.input_matrix = np.zeros((2, 1))  # B, its dt entry set per step
        self.initialize(0.0, 0.0)

    def initialize(self, angle, bias, bias_variance=None):
        """Start from a tilt [rad] and bias [rad/s]; P0 from R and Q_bias."""
        self.filter.x = np.array([[angle], [bias]])
        if bias_variance is None:
            bias_variance = 100.0 * self.process_variance[1, 1]
        self.filter.P = np.diag([self.filter.R[0, 0], bias_variance])

    def step(self, dt, rate, measured_angle):
        """Predict over ``dt`` [s] with gyro ``rate`` [rad/s], update with θ_acc [rad]."""
        self.transition[0, 1] = -dt
        self.input_matrix[0, 0] = dt
        self.filter.predict(u=rate, B=self.input_matrix, F=self.transition,
                            Q=self.process_variance * (dt / self.nominal_period))
        self.filter.update(measured_angle)

    @property
    def angle(self):
        """θ estimate [rad]."""
        return float(self.filter.x[0, 0])

    @property
    def bias(self):
        """Gyro bias estimate [rad/s]."""
        return float(self.filter.x[1, 0])

    @property
    def covariance(self):
        """P, 2×2 [rad², rad²/s, (rad/s)²]."""
        return self.filter.P.copy()
