"""Start-up gyro zero-rate calibration while the robot is held still.

§6.1 found a zero-rate offset of about 2.87 °/s, to be "corrected for in
software"; Pololu's Balboa averages about 100 samples at start-up. If the
pitch rate scatters more than a still robot's would, the robot moved: the
batch is discarded and counted, and collection starts over.
"""

import numpy as np


class GyroCalibrator:
    """Averages ``samples`` gyro readings.

    :param samples: how many [-].
    :param max_rate_std: largest pitch-rate standard deviation of a still
        robot [rad/s].
    """

    def __init__(self, samples, max_rate_std=0.05):
        self.samples = samples
        self.max_rate_std = max_rate_std
        self.restarts = 0
        self.reset()

    def reset(self):
        self.rates = []
        self.tilts = []
        self.offset = None
        self.tilt = None

    @property
    def done(self):
        return self.offset is not None

    def add(self, rate, tilt):
        """Add one gyro vector [rad/s] and accelerometer tilt [rad]; True when done."""
        self.rates.append(np.asarray(rate, dtype=float))
        self.tilts.append(float(tilt))
        if len(self.rates) < self.samples:
            return False
        rates = np.array(self.rates)
        if self.robot_moved(rates):
            self.restarts += 1
            self.reset()
            return False
        self.offset = rates.mean(axis=0)
        self.tilt = float(np.mean(self.tilts))
        return True

    def robot_moved(self, rates):
        return bool(np.any(rates.std(axis=0) > self.max_rate_std))
