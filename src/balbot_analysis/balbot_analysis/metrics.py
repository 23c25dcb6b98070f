"""Numbers that judge a balancing run (plain numpy, SI units).

Times are in seconds, angles in radians, torques in N·m, unless a name
says otherwise.
"""

import numpy as np

#: |effort| within this of the limit counts as saturated [N·m].
SATURATION_TOLERANCE = 1e-9


def tilt_response(t, theta, band):
    """Peak tilt, settling time and the residual tilt after settling.

    :param t: sample times from the start of the run [s].
    :param theta: body pitch θ [rad].
    :param band: |θ| ≤ band counts as settled [rad].
    :returns: dict with ``max_abs_theta`` [rad]; ``settling_time`` [s], the
        time of the first sample after which |θ| never leaves the band
        (None when the last sample is outside it); ``rms_theta_after_settling``
        [rad] over the samples from then on (None if not settled).
    """
    t, theta = np.asarray(t, float), np.asarray(theta, float)
    outside = np.flatnonzero(np.abs(theta) > band)
    if len(outside) and outside[-1] == len(theta) - 1:
        settled_from = None
    else:
        settled_from = outside[-1] + 1 if len(outside) else 0
    return {
        'max_abs_theta': float(np.max(np.abs(theta))),
        'settling_time': None if settled_from is None else float(t[settled_from] - t[0]),
        'rms_theta_after_settling': None if settled_from is None else rms(theta[settled_from:]),
    }


def wheel_travel(phi, wheel_radius):
    """Ground travel x = R (φ − φ₀) of the wheels.

    :param phi: absolute wheel angle φ [rad]. :param wheel_radius: R [m].
    :returns: dict of ``max_excursion`` max |x| [m], ``final_position`` [m]
        and ``path_length`` Σ|Δx| [m].
    """
    x = wheel_radius * (np.asarray(phi, float) - phi[0])
    return {
        'max_excursion': float(np.max(np.abs(x))),
        'final_position': float(x[-1]),
        'path_length': float(np.sum(np.abs(np.diff(x)))),
    }


def saturation(effort, max_torque):
    """Share of torque samples with a wheel at its limit.

    :param effort: (samples, wheels) commanded torque per wheel [N·m].
    :param max_torque: limit per wheel [N·m].
    :returns: dict of ``saturated_share`` (samples with any wheel saturated
        over all samples), ``saturated_samples`` and ``max_abs_effort`` [N·m].
        Samples arrive at the control rate, so the share of samples is the
        share of time.
    """
    effort = np.abs(np.atleast_2d(np.asarray(effort, float)))
    saturated = np.any(is_saturated(effort, max_torque), axis=1)
    return {
        'saturated_share': float(np.mean(saturated)),
        'saturated_samples': int(np.sum(saturated)),
        'max_abs_effort': float(np.nanmax(effort)),
    }


def is_saturated(effort, max_torque):
    return np.abs(effort) >= max_torque - SATURATION_TOLERANCE


def rmsd_against_truth(t_estimate, estimate, t_truth, truth):
    """Root-mean-squared deviation of an estimate from the truth (A.2: ``norm(z − z_filt)/sqrt(n)``).

    The truth is interpolated at the estimate's times; estimate samples
    outside the truth's time span are left out.

    :returns: (rmsd, samples compared), rmsd None if none overlap.
    """
    t_estimate, estimate = np.asarray(t_estimate, float), np.asarray(estimate, float)
    order = np.argsort(t_truth)
    t_truth, truth = np.asarray(t_truth, float)[order], np.asarray(truth, float)[order]
    inside = (t_estimate >= t_truth[0]) & (t_estimate <= t_truth[-1]) & np.isfinite(estimate)
    if not inside.any():
        return None, 0
    error = estimate[inside] - np.interp(t_estimate[inside], t_truth, truth)
    return rms(error), int(inside.sum())


def latency(log_ns, stamp_ns):
    """Percentiles of log time − header stamp.

    :returns: dict of ``p50``, ``p99``, ``max`` [s] and ``samples``.
    """
    delay = (np.asarray(log_ns, np.int64) - np.asarray(stamp_ns, np.int64)) * 1e-9
    return {
        'p50': float(np.percentile(delay, 50)),
        'p99': float(np.percentile(delay, 99)),
        'max': float(np.max(delay)),
        'samples': int(len(delay)),
    }


def stream_statistics(times_ns):
    """Rate, gaps and an estimate of dropped samples of one message stream.

    :param times_ns: sample times [ns] (header stamps, or log times for
        messages without a meaningful stamp), in arrival order.
    :returns: dict of ``count``, ``rate`` [Hz], ``period`` (median sample
        interval) [s], ``max_gap`` [s], ``dropped`` (Σ round(gap/period) − 1
        over gaps longer than 1.5 periods), ``duplicates`` (repeated times)
        and ``out_of_order`` (times earlier than the one before). With header
        stamps, a dropped sample is one missing from the stamp sequence: lost
        on the way, or never published (a sim or driver overrun).
    """
    times = np.asarray(times_ns, np.int64)
    stats = {'count': int(len(times)), 'rate': None, 'period': None, 'max_gap': None, 'dropped': 0}
    steps = np.diff(times) * 1e-9
    stats['duplicates'] = int(np.sum(steps == 0))
    stats['out_of_order'] = int(np.sum(steps < 0))
    ordered = np.diff(np.sort(times)) * 1e-9
    ordered = ordered[ordered > 0]
    if len(ordered) == 0:
        return stats
    period = float(np.median(ordered))
    span = (times.max() - times.min()) * 1e-9
    long_gaps = ordered[ordered > 1.5 * period]
    stats.update(
        rate=(len(ordered)) / span,
        period=period,
        max_gap=float(ordered.max()),
        dropped=int(np.sum(np.round(long_gaps / period) - 1)),
    )
    return stats


def rms(values):
    values = np.asarray(values, float)
    return float(np.sqrt(np.mean(values**2)))
