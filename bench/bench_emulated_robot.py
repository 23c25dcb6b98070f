"""The twin against the emulated robot: the main job both ways, the same start and push (issue 25).

    ./balbot run python bench/bench_emulated_robot.py [--runs 3] [--emulator-parameter-set NAME|PATH]
                                                      [--out bench/results/emulated_robot.json]

Runs ``twin_demo`` (``./balbot twin``) ``--runs`` times on the twin and as
many with ``--emulated-robot``, alternating, each a fresh graph, and reads
each run's ``summary.json``: max |θ|, settling time, RMS θ after settling
(the limit cycle that duty and encoder quantization leave on the emulated
robot), the estimate's RMSD against the ground truth, the saturation share,
the sensor-to-torque latency (lqr_node's own, via the recorder, and on the
emulated robot qik_node's to its serial write). While the robot runs free
(from the release to the end), it samples each node process's CPU time from
``/proc`` (user + system, all threads) and reports it as cores.

The twin's runs are the baseline of the same session: ``ratio`` is the
emulated robot's median over the twin's.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from machine import machine_description

TICKS = os.sysconf('SC_CLK_TCK')
DURATION = 12.0  # s after the release, twin_demo's default
METRICS = {  # name: (summary section, key, scale to the reported unit)
    'max_abs_theta_deg': ('tilt', 'max_abs_theta_rad', 57.29577951308232),
    'settling_time_s': ('tilt', 'settling_time_s', 1.0),
    'rms_theta_after_settling_deg': ('tilt', 'rms_theta_after_settling_rad', 57.29577951308232),
    'kalman_rmsd_deg': ('estimator', 'kalman_rmsd_rad', 57.29577951308232),
    'saturated_share': ('saturation', 'saturated_share', 1.0),
    'controller_p50_ms': ('latency', 'controller_p50_s', 1e3),
    'controller_p99_ms': ('latency', 'controller_p99_s', 1e3),
    'recorder_p50_ms': ('latency', 'sensor_to_torque_p50_s', 1e3),
    'recorder_p99_ms': ('latency', 'sensor_to_torque_p99_s', 1e3),
    'drive_p50_ms': ('latency', 'drive_p50_s', 1e3),
    'drive_p99_ms': ('latency', 'drive_p99_s', 1e3),
}


def node_processes():
    """{pid: node executable} of the balbot node processes running now."""
    found = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            arguments = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        for argument in arguments:
            text = argument.decode(errors='replace')
            if '/lib/balbot_' in text:
                found[int(entry.name)] = text.rsplit('/', 1)[-1]
                break
    return found


def cpu_seconds(pid):
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


def one_run(emulated, output, parameter_set):
    command = [sys.executable, '-m', 'balbot_bringup.twin_demo', '--output', str(output)]
    if emulated:
        command += ['--emulated-robot'] + (['--emulator-parameter-set', parameter_set] if parameter_set else [])
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    cpu, log = {}, []
    for line in process.stdout:
        log.append(line)
        if line.startswith('[twin] released'):
            time.sleep(0.5)  # the release's own transients
            start = {pid: (name, cpu_seconds(pid)) for pid, name in node_processes().items()}
            begun = time.monotonic()
            time.sleep(DURATION - 1.5)  # the free run, ending before the nodes are stopped
            elapsed = time.monotonic() - begun
            for pid, (name, seconds) in start.items():
                try:
                    cpu[name] = round((cpu_seconds(pid) - seconds) / elapsed, 3)
                except OSError:
                    pass
    process.wait()
    summary_path = Path(f'{output}_analysis') / 'summary.json'
    if not summary_path.exists():
        return {'exit_code': process.returncode, 'error': ''.join(log[-15:])}
    summary = json.loads(summary_path.read_text())
    figures = {}
    for name, (section, key, scale) in METRICS.items():
        value = summary.get(section, {}).get(key)
        figures[name] = None if value is None else round(value * scale, 4)
    return {'exit_code': process.returncode, 'outcome': summary['outcome']['result'], **figures, 'cpu_cores': cpu}


def medians(runs):
    table = {}
    for name in METRICS:
        values = [run[name] for run in runs if run.get(name) is not None]
        table[name] = round(statistics.median(values), 4) if values else None
    processes = sorted({name for run in runs for name in run.get('cpu_cores', {})})
    table['cpu_cores'] = {name: round(statistics.median(run['cpu_cores'][name] for run in runs
                                                        if name in run.get('cpu_cores', {})), 3)
                          for name in processes}
    table['cpu_cores_total'] = round(sum(table['cpu_cores'].values()), 3)
    table['balanced'] = f'{sum(run.get("outcome") == "balanced" for run in runs)} of {len(runs)}'
    return table


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--emulator-parameter-set', help="the emulated robot's own parameter set")
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'emulated_robot.json')
    parser.add_argument('--bags', type=Path, default=Path('out') / time.strftime('bench_emulated_robot_%Y%m%d_%H%M%S'),
                        help='where the runs\' bags and analyses stay (default out/bench_emulated_robot_<time>)')
    arguments = parser.parse_args(argv)
    runs = {'twin': [], 'emulated_robot': []}
    arguments.bags.mkdir(parents=True, exist_ok=True)
    for index in range(arguments.runs):
        for mode in runs:
            output = arguments.bags / f'{mode}_{index}'
            result = one_run(mode == 'emulated_robot', output, arguments.emulator_parameter_set)
            runs[mode].append({'bag': str(output), **result})
            print(f'{mode} {index + 1}: {result.get("outcome", result)}', file=sys.stderr, flush=True)
    table = {mode: medians(results) for mode, results in runs.items()}
    ratio = {name: round(table['emulated_robot'][name] / table['twin'][name], 2)
             for name in METRICS if table['emulated_robot'][name] and table['twin'][name]}
    results = {'machine': machine_description(), 'emulator_parameter_set': arguments.emulator_parameter_set,
               'medians': table, 'ratio_emulated_to_twin': ratio, 'runs': runs}
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text(json.dumps(results, indent=2) + '\n')
    print(json.dumps({'medians': table, 'ratio_emulated_to_twin': ratio}, indent=2))


if __name__ == '__main__':
    main()
