"""mpc_node against lqr_node in the loop at 200 Hz: solve time and CPU per sample (issue 27).

    ./balbot run python bench/bench_mpc.py [--runs 3] [--tilt-deg 5] [--out bench/results/mpc.json]

Runs the main job (``twin_demo``: the twin from ``--tilt-deg``, 5° by default, and its push) ``--runs`` times with
``--controller lqr`` and as many with ``--controller mpc``, alternating, each a fresh graph. From each:

* the controller process's CPU time over the free run (``/proc``, user + system, all threads), as
  cores, and per answered state (the states come at 200 Hz): µs per sample;
* the controller's own sensor-to-torque latency p50/p99 (its diagnostics, via the bag's summary);
* mpc_node's QP solve time p50/p99/max per sample and its fallbacks, from its last diagnostics in the bag.

lqr_node's runs are the baseline of the same session: ``ratio`` is mpc's median over lqr's.
"""

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bench_emulated_robot import DURATION, cpu_seconds, node_processes
from machine import machine_description

from balbot_analysis.bag_io import read_bag
from balbot_model import interface

RATE = 200.0  # states per second the controller answers
MPC_KEYS = ('mpc_solves', 'mpc_solve_p50', 'mpc_solve_p99', 'mpc_solve_max', 'mpc_fallbacks_failed',
            'mpc_fallbacks_late', 'mpc_saturated_share')


def last_values(bag, node):
    """The last diagnostics values of ``node`` in the bag that carry an MPC solve count, else {}."""
    topic = read_bag(bag, topics=[f'/{interface.TOPIC_DIAGNOSTICS}']).topic(interface.TOPIC_DIAGNOSTICS, '/')
    for message in reversed(topic.messages if topic is not None else []):
        for status in message.status:
            values = {v.key: v.value for v in status.values}
            if status.name.startswith(node) and 'mpc_solves' in values:
                return {key: float(values[key]) for key in MPC_KEYS if key in values}
    return {}


def one_run(controller, output, tilt):
    command = [sys.executable, '-m', 'balbot_bringup.twin_demo', '--controller', controller, '--output', str(output),
               '--tilt-deg', str(tilt)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node, cores, log = f'{controller}_node', None, []
    for line in process.stdout:
        log.append(line)
        if line.startswith('[twin] released'):
            time.sleep(0.5)  # the release's own transients
            pids = [pid for pid, name in node_processes().items() if name == node]
            start = {pid: cpu_seconds(pid) for pid in pids}
            begun = time.monotonic()
            time.sleep(DURATION - 1.5)  # the free run, ending before the nodes are stopped
            elapsed = time.monotonic() - begun
            cores = sum(cpu_seconds(pid) - seconds for pid, seconds in start.items()) / elapsed
    process.wait()
    summary_path = Path(f'{output}_analysis') / 'summary.json'
    if not summary_path.exists() or cores is None:
        return {'exit_code': process.returncode, 'error': ''.join(log[-15:])}
    summary = json.loads(summary_path.read_text())
    latency = summary.get('latency', {})
    result = {'exit_code': process.returncode, 'outcome': summary['outcome']['result'],
              'cpu_cores': round(cores, 4), 'cpu_us_per_sample': round(cores / RATE * 1e6, 1),
              'controller_p50_ms': round(latency.get('controller_p50_s', float('nan')) * 1e3, 3),
              'controller_p99_ms': round(latency.get('controller_p99_s', float('nan')) * 1e3, 3)}
    if controller == 'mpc':
        values = last_values(output, node)
        result.update({key: round(value * 1e3, 4) if key.startswith('mpc_solve_') else value
                       for key, value in values.items()})
    return result


def medians(runs):
    keys = sorted({key for run in runs for key, value in run.items() if isinstance(value, float)})
    table = {key: round(statistics.median(run[key] for run in runs if key in run), 4) for key in keys}
    table['balanced'] = f'{sum(run.get("outcome") == "balanced" for run in runs)} of {len(runs)}'
    return table


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--tilt-deg', type=float, default=5.0,
                        help='start tilt; from 5 deg the plan never meets the battery, from 15 deg it does at first')
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'mpc.json')
    parser.add_argument('--bags', type=Path, default=Path('out') / time.strftime('bench_mpc_%Y%m%d_%H%M%S'))
    arguments = parser.parse_args(argv)
    arguments.bags.mkdir(parents=True, exist_ok=True)
    runs = {'lqr': [], 'mpc': []}
    for index in range(arguments.runs):
        for controller in runs:
            output = arguments.bags / f'{controller}_{index}'
            result = one_run(controller, output, arguments.tilt_deg)
            runs[controller].append({'bag': str(output), **result})
            print(f'{controller} {index + 1}: {result}', file=sys.stderr, flush=True)
    table = {controller: medians(results) for controller, results in runs.items()}
    ratio = {key: round(table['mpc'][key] / table['lqr'][key], 2)
             for key in ('cpu_us_per_sample', 'controller_p50_ms', 'controller_p99_ms')
             if table['mpc'].get(key) and table['lqr'].get(key)}
    results = {'machine': machine_description(), 'tilt_deg': arguments.tilt_deg, 'medians': table,
               'ratio_mpc_to_lqr': ratio, 'runs': runs}
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text(json.dumps(results, indent=2) + '\n')
    print(json.dumps({'medians': table, 'ratio_mpc_to_lqr': ratio}, indent=2))


if __name__ == '__main__':
    main()
