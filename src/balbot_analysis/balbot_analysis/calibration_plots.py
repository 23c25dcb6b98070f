"""Figures 13-15 of §6.1 for a :class:`~balbot_analysis.calibration.Calibration` (degrees, as the paper)."""

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.stats import norm  # noqa: E402

DPI = 100


def write_all(calibration, directory):
    """Write Fig. 13, 14 and 15; returns {name: path}."""
    written = {}
    for name, plot in (('fig13_noise', plot_noise), ('fig14_errors', plot_errors), ('fig15_histograms', plot_fits)):
        figure = plot(calibration)
        path = directory / f'{name}.png'
        figure.savefig(path, dpi=DPI)
        plt.close(figure)
        written[name] = path
    return written


def plot_noise(calibration):
    """Fig. 13: static noise (left) and the known-angle characterization (right)."""
    curves = calibration.curves
    still = curves['still']
    figure, (static, known) = plt.subplots(1, 2, figsize=(11, 4), layout='constrained')
    rate = np.degrees(curves['pitch_rate'] - calibration.gyro_offset[1])
    static.plot(curves['t'][still], rate[still], 'g.', ms=1, label='gyro rate − offset [deg/s]')
    angle_error = np.degrees(curves['accel_angle'] - curves['known_angle'])
    static.plot(curves['t'][still], angle_error[still], 'b.', ms=1, label='accel angle − known [deg]')
    static.set_title('Static noise')
    known.plot(curves['t'], np.degrees(curves['accel_angle']), 'b', lw=0.6, label='accelerometer angle')
    known.plot(curves['t'], np.degrees(curves['gyro_angle']), 'g', lw=1.2, label='gyro angle')
    known.plot(curves['t'], np.degrees(curves['known_angle']), 'k', lw=2, label='known angle')
    known.set_title('Known-angle characterization')
    for axis in (static, known):
        axis.set_xlabel('time [s]')
        axis.grid(True)
        axis.legend(fontsize='small')
    known.set_ylabel('angle [deg]')
    return figure


def plot_errors(calibration):
    """Fig. 14: gyro (left) and accelerometer (right) error with mean and ±1σ."""
    curves = calibration.curves
    figure, axes = plt.subplots(1, 2, figsize=(11, 4), layout='constrained', sharey=False)
    for axis, key, fit, title in _pairs(calibration, axes):
        errors = np.degrees(curves[key])
        mean, std = np.degrees(fit.mean), np.degrees(np.sqrt(fit.variance))
        axis.plot(curves['t_still'], errors, '.', ms=1, color='0.4', label='error')
        axis.axhline(mean, color='r', label=f'mean {mean:.3f}°')
        for level in (mean - std, mean + std):
            axis.axhline(level, color='r', ls='--', lw=0.8)
        axis.set_title(f'{title} error (±1σ = {std:.3f}°)')
        axis.set_xlabel('time [s]')
        axis.set_ylabel('error [deg]')
        axis.grid(True)
        axis.legend(fontsize='small')
    return figure


def plot_fits(calibration):
    """Fig. 15: error histograms with their Gaussian fits."""
    curves = calibration.curves
    figure, axes = plt.subplots(1, 2, figsize=(11, 4), layout='constrained')
    for axis, key, fit, title in _pairs(calibration, axes):
        errors = np.degrees(curves[key])
        mean, variance = np.degrees(fit.mean), fit.variance * np.degrees(1.0) ** 2
        axis.hist(errors, bins=60, density=True, color='0.75', edgecolor='0.5', lw=0.3)
        grid = np.linspace(errors.min(), errors.max(), 300)
        axis.plot(grid, norm.pdf(grid, mean, np.sqrt(variance)), 'r', lw=1.5)
        axis.set_title(f'{title}: N(μ = {mean:.3f}°, σ² = {variance:.4f} deg²)')
        axis.set_xlabel('error [deg]')
        axis.set_ylabel('density [1/deg]')
        axis.grid(True)
    return figure


def _pairs(calibration, axes):
    return (
        (axes[0], 'gyro_error', calibration.gyro_angle_error, 'Gyroscope'),
        (axes[1], 'accel_error', calibration.accel_angle_error, 'Accelerometer'),
    )
