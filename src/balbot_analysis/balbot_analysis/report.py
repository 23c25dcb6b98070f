"""The analysis summary as JSON (SI, as computed) and as Markdown (paper units: deg, ms)."""

import json
import math


def write_json(summary, path):
    path.write_text(json.dumps(summary, indent=2, default=_plain) + '\n')


def markdown(summary, plots=()):
    """A short human-readable report of :func:`balbot_analysis.analysis.analyse`'s summary."""
    bag, tilt, sat, est, lat = (summary[k] for k in ('bag', 'tilt', 'saturation', 'estimator', 'latency'))
    options = summary['options']
    lines = [
        f'# Run analysis: `{bag["path"]}`',
        '',
        f'**{summary["outcome"]["reason"]}**',
        '',
        f'{bag["storage"]} bag, {bag["message_count"]} messages over {bag["duration_s"]:.2f} s'
        + ('' if bag['closed_cleanly'] else ' (recorder did not close it: read up to its last flush)'),
        '',
        '| quantity | value |',
        '| --- | --- |',
        f'| tilt source | `{tilt["source"]}`, run from {options["run_start_s"]:.3f} s, {tilt["duration_s"]:.2f} s |',
        f'| max \\|θ\\| | {_deg(tilt["max_abs_theta_rad"])} |',
        f'| settling time (\\|θ\\| ≤ {_deg(options["settle_band_rad"])}) | '
        f'{_num(tilt["settling_time_s"], "s", missing="– (not settled)")} |',
        f'| RMS θ after settling | {_deg(tilt["rms_theta_after_settling_rad"])} |',
        f'| wheel travel: max \\|x\\|, final x, path | {tilt["wheel_travel_max_m"]:.4f} m, '
        f'{tilt["wheel_final_position_m"]:.4f} m, {tilt["wheel_path_length_m"]:.4f} m |',
    ]
    if 'skipped' in sat:
        lines.append(f'| torque saturation | skipped: {sat["skipped"]} |')
    else:
        lines.append(
            f'| time in torque saturation | {100 * sat["saturated_share"]:.1f} % ({sat["saturated_samples"]} of '
            f'{sat["samples"]} samples; limit {options["max_torque_per_wheel_nm"]:.4f} N·m per wheel, '
            f'{options["max_torque_source"]}) |'
        )
    if 'kalman_rmsd_rad' in est:
        lines.append(f'| tilt RMSD: Kalman vs sim/state | {_deg(est["kalman_rmsd_rad"])} ({est["kalman_samples"]}) |')
    if 'accel_rmsd_rad' in est:
        lines.append(f'| tilt RMSD: raw accelerometer | {_deg(est["accel_rmsd_rad"])} ({est["accel_samples"]}) |')
    if 'rmsd_skipped' in est:
        lines.append(f'| tilt RMSD | skipped: {est["rmsd_skipped"]} |')
    if 'skipped' in lat:
        lines.append(f'| sensor-to-torque latency | skipped: {lat["skipped"]} |')
    else:
        lines.append(
            f'| sensor-to-torque latency via the recorder p50 / p99 / max | {_ms(lat["sensor_to_torque_p50_s"])} / '
            f'{_ms(lat["sensor_to_torque_p99_s"])} / {_ms(lat["sensor_to_torque_max_s"])} ({lat["samples"]}) |'
        )
    for prefix, what in (('controller', 'controller: sensor stamp → torque'),
                         ('drive', 'qik_node: sensor stamp → serial write')):
        if f'{prefix}_p99_s' in lat:
            lines.append(
                f'| loop latency ({what}) p50 / p99 / max | {_ms(lat[f"{prefix}_p50_s"])} / '
                f'{_ms(lat[f"{prefix}_p99_s"])} / {_ms(lat[f"{prefix}_max_s"])} ({lat[f"{prefix}_samples"]}) |'
            )
    lines += [
        '',
        '| topic | type | clock | count | rate | max gap | dropped | dup. | out of order |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for name, s in summary['streams'].items():
        lines.append(
            f'| `{name}` | {s["type"]} | {s["clock"]} | {s["count"]} | {_num(s["rate_hz"], "Hz", 1)} | '
            f'{_ms(s["max_gap_s"])} | {s["dropped"]} | {s["duplicates"]} | {s["out_of_order"]} |'
        )
    if plots:
        lines += [''] + [f'![{name}]({path.name})' for name, path in plots.items()]
    return '\n'.join(lines) + '\n'


def _deg(value):
    return '–' if value is None else f'{math.degrees(value):.3f}°'


def _ms(value):
    return '–' if value is None else f'{1e3 * value:.2f} ms'


def _num(value, unit, digits=3, missing='–'):
    return missing if value is None else f'{value:.{digits}f} {unit}'


def _plain(value):
    if hasattr(value, 'item'):
        return value.item()
    return str(value)
