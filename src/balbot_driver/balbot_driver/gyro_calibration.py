"""Start-up gyro calibration: the zero-rate offset, averaged while the robot is still.

The paper measured a zero-rate offset of about 2.87 °/s on its gyro (§6.1)
that "must be corrected for in software"; Pololu's Balboa averages about 100
samples at start-up. Samples whose spread shows the robot moved are thrown
away and the average starts again.
"""

import numpy as np


class GyroCalibration:
    """Mean gyro rate over ``samples`` readings, subtracted from later ones.

    :param samples: readings to average; 0 turns calibration off [-].
    :param max_std: largest per-axis standard deviation of a still robot [rad/s].
    """

    def __init__(self, samples, max_std):
        if samples < 0:
            raise ValueError(f'calibration samples must be >= 0, got {samples}')
        if not max_std > 0.0:
            raise ValueError(f'calibration max_std must be > 0 rad/s, got {max_std}')
        self.wanted = int(samples)
        self.max_std = max_std
        self.offset = np.zeros(3)
        self.restarts = 0
        self.spread = None
        self._readings = []
        self.done = self.wanted == 0

    def add(self, angular_velocity):
        """Take one reading [rad/s]; True once the offset is known."""
        if self.done:
            return True
        self._readings.append(np.asarray(angular_velocity, dtype=float))
        if len(self._readings) < self.wanted:
            return False
        readings = np.array(self._readings)
        self._readings = []
        self.spread = readings.std(axis=0)
        if np.any(self.spread > self.max_std):
            self.restarts += 1
            return False
        self.offset = readings.mean(axis=0)
        self.done = True
        return True

    def correct(self, angular_velocity):
        """``angular_velocity`` [rad/s] minus the zero-rate offset."""
        return np.asarray(angular_velocity, dtype=float) - self.offset
