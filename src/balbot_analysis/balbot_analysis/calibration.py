"""Sensor noise characterization of §6.1 from IMU samples (no rclpy).

The robot is held still in one or more *segments*, each at a known pitch
angle (a still-only recording is one segment at 0°, upright). From the
samples inside the segments:

- gyro zero-rate offset per axis: the mean rate (the paper: about 2.87 °/s);
  the rate noise: its standard deviation;
- accelerometer angle error: θ_acc − known angle, θ_acc = atan2(−a_x, a_z);
- gyro angle error: the gyro angle minus the known angle, where the gyro
  angle integrates the offset-corrected pitch rate (trapezoid rule) from the
  first segment's start, starting at that segment's angle; it runs through
  the moves between segments, so it holds scale and drift errors as the
  paper's known-angle test does (Fig. 13 right, Fig. 14);
- Gaussian fits of both errors (scipy.stats.norm.fit: mean and variance,
  Fig. 15).

As in §6.1, R = Var(accelerometer angle error) and Q_angle = Var(gyro angle
error), with the non-zero means overlooked (the filter assumes zero-mean
noise; they are reported). Q_angle from a still-only recording is the
spread of the gyro angle's drift over the recording, so it grows with its
length: record the known-angle test for a Q_angle comparable to the paper's.

IMU axes are REP-103 (x forward, z up, pitch about +y).
"""

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.stats import norm

from balbot_analysis.signals import accel_pitch

#: Fewest samples a segment must hold for its statistics to mean anything.
MIN_SEGMENT_SAMPLES = 20


class CalibrationError(ValueError):
    """Segments or samples unfit for calibration; the message says why."""


@dataclass(frozen=True)
class Segment:
    """The robot held still at a known angle.

    :param start: [s] after the first IMU sample. :param end: [s], > start.
    :param angle: known pitch θ [rad].
    """

    start: float
    end: float
    angle: float


@dataclass(frozen=True)
class GaussianFit:
    """Maximum-likelihood normal fit: ``mean`` and ``variance`` in the samples' unit (squared)."""

    mean: float
    variance: float
    samples: int

    @classmethod
    def of(cls, samples):
        mean, std = norm.fit(samples)
        return cls(float(mean), float(std**2), int(len(samples)))


@dataclass
class Calibration:
    """Result of :func:`calibrate`; all SI.

    :param gyro_offset: zero-rate offset (x, y, z) [rad/s].
    :param gyro_noise_std: rate noise about the offset (x, y, z) [rad/s].
    :param gyro_drift_rate: slope of the pitch rate over time in the
        segments [rad/s²], with ``gyro_drift_rate_stderr``.
    :param gyro_angle_error: fit of gyro angle − known angle [rad].
    :param accel_angle_error: fit of θ_acc − known angle [rad].
    :param sample_period: median IMU sample interval [s].
    """

    segments: tuple
    samples: int
    sample_period: float
    gyro_offset: np.ndarray
    gyro_noise_std: np.ndarray
    gyro_drift_rate: float
    gyro_drift_rate_stderr: float
    gyro_angle_error: GaussianFit
    accel_angle_error: GaussianFit
    curves: dict


def calibrate(t, gyro, accel, segments):
    """Characterize the IMU from samples inside ``segments``.

    :param t: sample times [s] after the first sample, increasing.
    :param gyro: (n, 3) angular rate [rad/s]. :param accel: (n, 3) [m/s²].
    :param segments: :class:`Segment` s, in time order, not overlapping.
    :raises CalibrationError: a segment outside the data, overlapping, or with
        fewer than :data:`MIN_SEGMENT_SAMPLES` samples.
    """
    t, gyro, accel = np.asarray(t, float), np.asarray(gyro, float), np.asarray(accel, float)
    segment_of = assign_segments(t, segments)
    still = segment_of >= 0
    known_angle = np.array([segments[i].angle if i >= 0 else np.nan for i in segment_of])

    offset = gyro[still].mean(axis=0)
    noise_std = gyro[still].std(axis=0)
    slope, slope_stderr = _drift(t[still], gyro[still, 1])

    first = int(np.flatnonzero(still)[0])
    gyro_angle = np.full(len(t), np.nan)
    gyro_angle[first:] = segments[0].angle + cumulative_trapezoid(gyro[first:, 1] - offset[1], t[first:], initial=0.0)
    theta_acc = accel_pitch(accel)
    gyro_error = gyro_angle[still] - known_angle[still]
    accel_error = theta_acc[still] - known_angle[still]
    return Calibration(
        segments=tuple(segments),
        samples=int(still.sum()),
        sample_period=float(np.median(np.diff(t))),
        gyro_offset=offset,
        gyro_noise_std=noise_std,
        gyro_drift_rate=slope,
        gyro_drift_rate_stderr=slope_stderr,
        gyro_angle_error=GaussianFit.of(gyro_error),
        accel_angle_error=GaussianFit.of(accel_error),
        curves={
            't': t,
            'still': still,
            'known_angle': known_angle,
            'pitch_rate': gyro[:, 1],
            'gyro_angle': gyro_angle,
            'accel_angle': theta_acc,
            'gyro_error': gyro_error,
            'accel_error': accel_error,
            't_still': t[still],
        },
    )


def assign_segments(t, segments):
    """Index of the segment each sample lies in, −1 outside all; validates the segments."""
    if not segments:
        raise CalibrationError('no segments: give at least one interval in which the robot was held still')
    duration = t[-1] - t[0]
    index = np.full(len(t), -1)
    previous_end = -np.inf
    for i, segment in enumerate(segments):
        where = f'segment {i + 1} ({segment.start:g}-{segment.end:g} s)'
        if not segment.end > segment.start:
            raise CalibrationError(f'{where}: end must be after start')
        if segment.start < previous_end:
            raise CalibrationError(f'{where}: overlaps the one before or is out of time order')
        if segment.start < 0.0 or segment.end > duration + 1e-9:
            raise CalibrationError(f'{where}: outside the recording (0-{duration:.3f} s)')
        inside = (t >= segment.start) & (t <= segment.end)
        if inside.sum() < MIN_SEGMENT_SAMPLES:
            raise CalibrationError(f'{where}: {inside.sum()} IMU samples, need at least {MIN_SEGMENT_SAMPLES}')
        index[inside] = i
        previous_end = segment.end
    return index


def _drift(t, rate):
    """Least-squares slope of the rate over time and its standard error."""
    if len(t) < 3:
        return 0.0, float('inf')
    (slope, _), covariance = np.polyfit(t, rate, 1, cov=True)
    return float(slope), float(np.sqrt(covariance[0, 0]))
