"""Paper-style analysis of a recorded balancing run (no rclpy).

:func:`analyse` turns a :class:`~balbot_analysis.bag_io.Bag` into a summary
(plain dict, SI units, ready for JSON) and the curves the plots need.

Choices, stated once:

- Time axis: header stamps (sensor time), from the earliest stamp of the
  run's sensor-derived topics. The *run* starts at ``start`` if given; else,
  with ``sim/state``, at its earliest-stamped sample with a non-zero rate
  (the twin released from its hold); else at the first ``wheel_torque`` sample with a
  non-zero effort (on the robot: the controller acting).
- Tilt and travel come from the ground truth ``sim/state`` when the bag has
  it, else from the estimator's ``state``.
- Saturation share: over the control law's outputs in the run, i.e. the
  ``wheel_torque`` samples stamped at or after the run start whose stamp is
  that of a ``state`` sample (every torque when the bag has no ``state``);
  the controller's degraded-mode outputs between states are left out. A
  sample is saturated when a wheel's |effort| is within 1e-9 N·m of the
  per-wheel limit. The bag does not carry
  the controller's ``max_torque``, so the limit is given, or inferred from
  the parameter set as lqr_node does (both motors' stall torque at the
  battery voltage, capped at ``drive.torque_limit``), split over the wheels.
- Estimator RMSD (A.2): ``state`` pitch and the raw accelerometer angle
  θ_acc = atan2(−a_x, a_z) of ``imu/data_raw``, each against ``sim/state``
  interpolated at their stamps.
- Sensor-to-torque latency: log time of ``wheel_torque`` minus its header
  stamp, over the run's torques whose stamp is that of a ``state`` sample
  (the watchdog's zero torques carry their own time and are left out; so
  are answers before the run, as while the twin is held, which is also
  when lqr_node's own figures, since it was enabled, leave them out). Log time
  is the recorder's receive time, so the figure includes one DDS hop to the
  recorder. The loop's own latency, without that hop, is lqr_node's
  (``controller_*``): state stamp to its torque, every answered state since
  the node started or was last enabled, from its last ``diagnostics`` in the
  bag.
- Outcome: the run *fell* when max |θ| of the run reached ``fall_angle``
  (lqr_node's default, 45°), *did not settle* when |θ| never stayed within
  the settle band, else it *balanced*; ``summary['outcome']`` holds the word
  and one line saying why (``./balbot twin`` prints it and exits 1 unless
  balanced).
- Covariance (Fig. 19): the full 2×2 Kalman P is not in a standard message;
  ``imu/data`` carries P[0,0] in ``orientation_covariance[4]`` and P[1,1] in
  ``angular_velocity_covariance[4]``. The norm shown is that of diag(P),
  max(P[0,0], P[1,1]) (the 2-norm, as MATLAB's ``norm`` in A.2).
"""

import math
from dataclasses import dataclass

import numpy as np

from balbot_analysis import metrics
from balbot_analysis.bag_io import BagError
from balbot_analysis.signals import header_stamps_ns, imu_series, joint_series
from balbot_model import interface
from balbot_model.actuator import stall_limited_torque

TRUTH, ESTIMATE, TORQUE = interface.TOPIC_SIM_STATE, interface.TOPIC_STATE, interface.TOPIC_WHEEL_TORQUE
RAW_IMU, FILTERED_IMU = interface.TOPIC_IMU_RAW, interface.TOPIC_IMU_FILTERED
DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
STAMPED_TOPICS = (TRUTH, ESTIMATE, RAW_IMU, FILTERED_IMU, TORQUE, interface.TOPIC_JOINT_STATES)
#: Median log − stamp beyond this means the stamps are on another clock [s].
PLAUSIBLE_LATENCY = 10.0


@dataclass
class AnalysisOptions:
    """:param wheel_radius: R [m]. :param max_torque: saturation limit per wheel [N·m].
    :param settle_band: |θ| band that counts as settled [rad]. :param start: run start
    after the first stamp [s], None to detect it. :param namespace: of the recorded topics.
    :param fall_angle: |θ| at which the run counts as fallen [rad].
    """

    wheel_radius: float
    max_torque: float
    max_torque_source: str
    settle_band: float
    start: float | None = None
    namespace: str = '/'
    fall_angle: float = math.radians(45.0)  # lqr_node's default fall_angle


def inferred_max_torque(robot):
    """Per-wheel torque limit lqr_node applies by default [N·m] (its ``default_max_torque`` / count)."""
    return stall_limited_torque(robot) / robot.motor.count


@dataclass
class Analysis:
    summary: dict
    curves: dict


def analyse(bag, options, required=()):
    """Summary and curves of one run.

    :raises BagError: a required topic is missing, the bag has neither
        ``sim/state`` nor ``state``, or a topic has an unexpected type.
    """
    missing = [t for t in required if bag.topic(t, options.namespace) is None]
    if missing:
        raise BagError(f'{bag.path}: missing topic(s) {missing}; the bag has {sorted(bag.topics)}')
    series = _load_series(bag, options.namespace)
    if TRUTH not in series and ESTIMATE not in series:
        raise BagError(
            f'{bag.path}: missing topic: neither {TRUTH} nor {ESTIMATE} is in the bag '
            f'(namespace {options.namespace!r}; the bag has {sorted(bag.topics)})'
        )
    t0_ns = min(int(s.stamp_ns.min()) for s in series.values())
    start_ns = _run_start(series, t0_ns, options.start)
    curves = {'t0_ns': t0_ns, 'start': (start_ns - t0_ns) * 1e-9, 'max_torque': options.max_torque}
    tilt = _tilt(series, t0_ns, start_ns, options, curves)
    summary = {
        'outcome': outcome(tilt, options),
        'bag': _bag_summary(bag),
        'options': {
            'wheel_radius_m': options.wheel_radius,
            'max_torque_per_wheel_nm': options.max_torque,
            'max_torque_source': options.max_torque_source,
            'settle_band_rad': options.settle_band,
            'run_start_s': curves['start'],
        },
        'tilt': tilt,
        'saturation': _saturation(series, t0_ns, start_ns, options, curves),
        'estimator': _estimator(series, t0_ns, curves),
        'latency': {**_latency(series, start_ns),
                    **_node_latency(bag, options.namespace, interface.HARDWARE_CONTROLLER, 'controller'),
                    **_node_latency(bag, options.namespace, interface.HARDWARE_DRIVE, 'drive')},
        'streams': _streams(bag),
    }
    return Analysis(summary, curves)


def outcome(tilt, options):
    """``{'result': 'balanced' | 'fell' | 'did_not_settle', 'reason': one line}`` of a run's tilt summary."""
    worst, settled = tilt['max_abs_theta_rad'], tilt['settling_time_s']
    if worst >= options.fall_angle:
        return {'result': 'fell', 'reason': f'fell: max |theta| {math.degrees(worst):.1f} deg reached the fall angle '
                                            f'{math.degrees(options.fall_angle):.0f} deg'}
    band = f'{math.degrees(options.settle_band):g} deg'
    if settled is None:
        return {'result': 'did_not_settle', 'reason': f'did not settle: |theta| never stayed within {band} '
                                                      f'(max {math.degrees(worst):.1f} deg)'}
    return {'result': 'balanced', 'reason': f'balanced: max |theta| {math.degrees(worst):.1f} deg, within {band} '
                                            f'after {settled:.2f} s'}


def _load_series(bag, namespace):
    loaders = {
        TRUTH: joint_series,
        ESTIMATE: joint_series,
        TORQUE: joint_series,
        interface.TOPIC_JOINT_STATES: joint_series,
        RAW_IMU: imu_series,
        FILTERED_IMU: imu_series,
    }
    return {name: loaders[name](topic) for name in STAMPED_TOPICS if (topic := bag.topic(name, namespace))}


def _seconds(stamp_ns, t0_ns):
    return (np.asarray(stamp_ns, np.int64) - t0_ns) * 1e-9


def _run_start(series, t0_ns, start):
    """When the run starts [ns]: ``start`` if given, else the twin's release, else the controller's first push."""
    if start is not None:
        return t0_ns + int(start * 1e9)
    truth = series.get(TRUTH)
    if truth is not None:
        # A held twin reports exactly zero rates; the first non-zero one is the release.
        moving = np.flatnonzero(np.any(np.nan_to_num(truth.velocity) != 0.0, axis=1))
        if len(moving):
            return int(truth.stamp_ns[moving].min())
    torque = series.get(TORQUE)
    if torque is not None:
        acting = np.flatnonzero(np.any(np.nan_to_num(torque.effort) != 0.0, axis=1))
        if len(acting):
            return int(torque.stamp_ns[acting[0]])
    return t0_ns


def _tilt(series, t0_ns, start_ns, options, curves):
    source = TRUTH if TRUTH in series else ESTIMATE
    states = series[source]
    t = _seconds(states.stamp_ns, t0_ns)
    theta, phi = states.column('position', 'pitch'), states.column('position', 'wheel')
    curves['response'] = {'source': source, 't': t, 'theta': theta, 'x': options.wheel_radius * (phi - phi[0])}
    if ESTIMATE in series and source != ESTIMATE:
        estimate = series[ESTIMATE]
        phi_hat = estimate.column('position', 'wheel')
        curves['response']['estimate'] = {
            't': _seconds(estimate.stamp_ns, t0_ns),
            'theta': estimate.column('position', 'pitch'),
            'x': options.wheel_radius * (phi_hat - phi[0]),
        }
    run = states.stamp_ns >= start_ns
    if not run.any():
        raise BagError(f'{source}: no samples after the run start ({(start_ns - t0_ns) * 1e-9:.3f} s)')
    response = metrics.tilt_response(t[run], theta[run], options.settle_band)
    travel = metrics.wheel_travel(phi[run], options.wheel_radius)
    return {
        'source': source,
        'samples': int(run.sum()),
        'duration_s': float(t[run][-1] - t[run][0]),
        'max_abs_theta_rad': response['max_abs_theta'],
        'settling_time_s': response['settling_time'],
        'rms_theta_after_settling_rad': response['rms_theta_after_settling'],
        'wheel_travel_max_m': travel['max_excursion'],
        'wheel_final_position_m': travel['final_position'],
        'wheel_path_length_m': travel['path_length'],
    }


def _saturation(series, t0_ns, start_ns, options, curves):
    torque = series.get(TORQUE)
    if torque is None:
        return {'skipped': f'no {TORQUE} in the bag'}
    curves['torque'] = {'t': _seconds(torque.stamp_ns, t0_ns), 'effort': torque.effort, 'names': torque.names}
    run = control_outputs(series) & (torque.stamp_ns >= start_ns)
    if not run.any():
        return {'skipped': f'no {TORQUE} answering a {ESTIMATE} sample after the run start'}
    result = metrics.saturation(torque.effort[run], options.max_torque)
    return {
        'samples': int(run.sum()),
        'saturated_share': result['saturated_share'],
        'saturated_samples': result['saturated_samples'],
        'max_abs_effort_nm': result['max_abs_effort'],
    }


def _estimator(series, t0_ns, curves):
    result = {}
    raw, filtered = series.get(RAW_IMU), series.get(FILTERED_IMU)
    estimate, truth = series.get(ESTIMATE), series.get(TRUTH)
    kalman = {}
    if raw is not None:
        kalman['observed'] = {'t': _seconds(raw.stamp_ns, t0_ns), 'theta': raw.accel_pitch}
    if estimate is not None:
        kalman['kalman'] = {'t': _seconds(estimate.stamp_ns, t0_ns), 'theta': estimate.column('position', 'pitch')}
    if truth is not None:
        kalman['actual'] = {'t': _seconds(truth.stamp_ns, t0_ns), 'theta': truth.column('position', 'pitch')}
    curves['kalman'] = kalman
    if filtered is not None:
        curves['covariance'] = {
            't': _seconds(filtered.stamp_ns, t0_ns),
            'pitch_variance': filtered.pitch_variance,
            'bias_variance': filtered.rate_variance,
            'norm': np.maximum(filtered.pitch_variance, filtered.rate_variance),
        }
        result['final_pitch_variance_rad2'] = float(filtered.pitch_variance[-1])
        result['final_bias_variance_rad2_s2'] = float(filtered.rate_variance[-1])
    if truth is None:
        result['rmsd_skipped'] = f'no ground truth ({TRUTH}) in the bag'
        return result
    for name, label in (('kalman', 'kalman_rmsd_rad'), ('observed', 'accel_rmsd_rad')):
        if name in kalman:
            value, samples = metrics.rmsd_against_truth(
                kalman[name]['t'], kalman[name]['theta'], kalman['actual']['t'], kalman['actual']['theta']
            )
            result[label], result[label.replace('rmsd_rad', 'samples')] = value, samples
    return result


def control_outputs(series):
    """Mask of the ``wheel_torque`` samples that answer a ``state`` sample (all of them without ``state``)."""
    torque, estimate = series[TORQUE], series.get(ESTIMATE)
    if estimate is None:
        return np.ones(len(torque.stamp_ns), bool)
    return np.isin(torque.stamp_ns, estimate.stamp_ns)


def _latency(series, start_ns):
    torque = series.get(TORQUE)
    if torque is None:
        return {'skipped': f'no {TORQUE} in the bag'}
    answers = control_outputs(series) & (torque.stamp_ns >= start_ns)
    if not answers.any():
        return {'skipped': f'no {TORQUE} stamp in the run matches a {ESTIMATE} stamp'}
    result = metrics.latency(torque.log_ns[answers], torque.stamp_ns[answers])
    if not 0.0 <= result['p50'] <= PLAUSIBLE_LATENCY:
        return {'skipped': f'header stamps are not on the recorder clock (median log - stamp {result["p50"]:.3g} s)'}
    return {
        'sensor_to_torque_p50_s': result['p50'],
        'sensor_to_torque_p99_s': result['p99'],
        'sensor_to_torque_max_s': result['max'],
        'samples': result['samples'],
    }


def _node_latency(bag, namespace, hardware_id, prefix):
    """A loop node's own sensor-to-output figures (lqr_node's to its torque, qik_node's to its serial write),
    from its last diagnostics that carry them, as ``<prefix>_p50_s`` ..."""
    topic = bag.topic(interface.TOPIC_DIAGNOSTICS, namespace)
    keys = {f'{prefix}_p50_s': interface.KEY_LATENCY_P50, f'{prefix}_p99_s': interface.KEY_LATENCY_P99,
            f'{prefix}_max_s': interface.KEY_LATENCY_MAX, f'{prefix}_samples': interface.KEY_LATENCY_SAMPLES}
    if topic is None or topic.msgtype != DIAGNOSTICS:
        return {}
    for message in reversed(topic.messages):
        for status in message.status:
            values = {v.key: v.value for v in status.values}
            if status.hardware_id == hardware_id and interface.KEY_LATENCY_P99 in values:
                try:
                    return {name: (int if name.endswith('_samples') else float)(values[key])
                            for name, key in keys.items()}
                except (KeyError, ValueError):
                    return {}
    return {}


def _streams(bag):
    """Statistics per topic; ``diagnostics`` per publishing node, since every node sends its own at ~1 Hz."""
    streams = {}
    for name, topic in sorted(bag.topics.items()):
        for label, indices in _sources(name, topic).items():
            stamps = _usable_stamps(topic, indices)
            clock = 'header' if stamps is not None else 'log'
            stats = metrics.stream_statistics(stamps if stamps is not None else topic.log_times[indices])
            streams[label] = {'type': topic.msgtype, 'clock': clock, **_rename_stream(stats)}
    return streams


def _sources(name, topic):
    """{label: message indices}: one stream per topic, or per status name for DiagnosticArray."""
    if topic.msgtype != DIAGNOSTICS:
        return {name: np.arange(len(topic.messages))}
    sources = {}
    for index, message in enumerate(topic.messages):
        source = message.status[0].name.split(':')[0] if message.status else '?'
        sources.setdefault(f'{name} [{source}]', []).append(index)
    return {label: np.array(indices) for label, indices in sources.items()}


def _usable_stamps(topic, indices):
    """Header stamps when the type has a header and they are set; else None."""
    if not topic.messages or not hasattr(topic.messages[0], 'header'):
        return None
    stamps = header_stamps_ns([topic.messages[i] for i in indices])
    return stamps if np.all(stamps > 0) else None


def _rename_stream(stats):
    units = {'rate': 'rate_hz', 'period': 'period_s', 'max_gap': 'max_gap_s'}
    return {units.get(k, k): v for k, v in stats.items()}


def _bag_summary(bag):
    end = max(int(t.log_times[-1]) for t in bag.topics.values() if len(t.log_times))
    return {
        'path': str(bag.path),
        'storage': bag.storage,
        'closed_cleanly': bag.closed_cleanly,
        'message_count': bag.message_count,
        'duration_s': (end - bag.start_ns) * 1e-9,
        'topics': {name: topic.msgtype for name, topic in sorted(bag.topics.items())},
    }
