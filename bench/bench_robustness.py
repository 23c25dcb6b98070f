"""Throughput of the robustness study serial and on Dask, memory per worker, and a worker killed mid-run (issue 29).

    ./balbot run python bench/bench_robustness.py [--samples 2048] [--chunk-samples 128]
                                                  [--out bench/results/robustness.json]

One run on this machine, the same samples, seed and chunks throughout
(``balbot_controller.robustness``, shipped tolerances, the shipped K):

* **serial**: ``run_study(spec, 'none')``, in this process; the baseline;
* **local_1**, **local_2**: a ``distributed.LocalCluster`` of 1 and 2
  worker processes (one thread each). The cluster's start-up is timed apart
  and each worker has imported the study before the clock starts, so the
  throughput is the study's, not the cluster's start;
* **memory per worker**: each worker process's peak RSS (``getrusage``'s
  ``ru_maxrss``) after its run, and distributed's own memory metric (the
  worker's process memory as its scheduler last heard it);
* **kill**: a LocalCluster of 2; once ~30 % of the tasks have finished, one
  worker process is sent SIGKILL. The scheduler re-runs its tasks on the
  other worker and on the nanny's replacement; the result must equal the
  serial one (the study's summary JSON, and every sample's outcomes and draws).

Throughput is simulations (drawn robots × tilts) per second of wall time;
ratios are against the serial run of the same invocation. ``--horizon`` and
``--physics-step`` exist for a quick smoke run only; the recorded figures
use the study's defaults (5 s, 1 ms). Timing belongs here, never in the tests.
"""

import argparse
import json
import os
import resource
import signal
import time
from pathlib import Path

import numpy as np
from machine import machine_description

from balbot_controller import robustness
from balbot_controller.recovery import RecoveryCriterion

KILL_AT = 0.3  # fraction of tasks finished before a worker is killed


def peak_rss_mib():
    """This process's peak resident set size [MiB] (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def import_study():
    """Run on each worker before timing: the first task would otherwise pay for the imports."""
    import balbot_controller.robustness  # noqa: F401

    return os.getpid()


def same_result(result, reference, spec, reference_json):
    """The study's report and every sample's outcomes and draws equal the reference's."""
    return (json.dumps(robustness.summarize(spec, result)) == reference_json
            and np.array_equal(result.outcomes, reference.outcomes)
            and np.array_equal(result.values, reference.values))


def timed(spec, chunk_samples, client=None, on_progress=None):
    started = time.perf_counter()
    result = robustness.run_study(spec, 'none', chunk_samples=chunk_samples, client=client, log=None,
                                  on_progress=on_progress)
    return result, time.perf_counter() - started


def throughput(spec, result, wall):
    simulations = result.outcomes.size
    return {'wall_s': round(wall, 3), 'compute_s': round(result.compute_seconds, 3), 'tasks': result.chunks,
            'simulations': simulations, 'simulations_per_s': round(simulations / wall, 2),
            'compute_ms_per_sample': round(1e3 * result.compute_seconds / spec.samples, 3),
            'compute_ms_per_simulation': round(1e3 * result.compute_seconds / simulations, 4)}


def start_cluster(workers):
    from distributed import Client, LocalCluster

    started = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    client.wait_for_workers(workers)
    pids = client.run(import_study)
    return cluster, client, pids, time.perf_counter() - started


def worker_memory(client):
    """Per worker: peak RSS [MiB] and distributed's last process-memory figure [MiB]."""
    peaks = client.run(peak_rss_mib)
    metrics = client.scheduler_info()['workers']
    return {address: {'peak_rss_mib': round(peaks[address], 1),
                      'distributed_memory_mib': round(metrics[address]['metrics']['memory'] / 2**20, 1)
                      if address in metrics else None}
            for address in sorted(peaks)}


def on_cluster(spec, chunk_samples, workers, reference, reference_json):
    cluster, client, _pids, startup = start_cluster(workers)
    try:
        result, wall = timed(spec, chunk_samples, client)
        row = throughput(spec, result, wall)
        row.update(workers=workers, cluster_start_s=round(startup, 3), memory=worker_memory(client),
                   equal_to_serial=same_result(result, reference, spec, reference_json))
        return row
    finally:
        client.close()
        cluster.close()


def kill_check(spec, chunk_samples, reference, reference_json):
    """Kill one of two workers with SIGKILL at ~30 % of the tasks; the result must still be the serial one."""
    cluster, client, pids, startup = start_cluster(2)
    victim_address = sorted(pids)[0]
    killed = {}

    def on_progress(done, total):
        if not killed and done >= KILL_AT * total:
            os.kill(pids[victim_address], signal.SIGKILL)
            killed.update(pid=pids[victim_address], worker=victim_address, after_tasks=done, of_tasks=total,
                          at_s=round(time.perf_counter() - started, 3))

    try:
        started = time.perf_counter()
        result, wall = timed(spec, chunk_samples, client, on_progress)
        row = throughput(spec, result, wall)
        row.update(cluster_start_s=round(startup, 3), killed=killed,
                   workers_after=len(client.scheduler_info()['workers']),
                   equal_to_serial=same_result(result, reference, spec, reference_json))
        return row
    finally:
        client.close()
        cluster.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=2048, help='drawn robots (default 2048)')
    parser.add_argument('--chunk-samples', type=int, default=128, help='drawn robots per task (default 128)')
    parser.add_argument('--tilts', type=float, nargs='+', default=list(robustness.DEFAULT_TILTS_DEG),
                        help='start tilts [deg]')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--horizon', type=float, default=5.0, help='simulated time [s]; lower only to smoke-test')
    parser.add_argument('--physics-step', type=float, default=1e-3, help='largest RK4 step [s]')
    parser.add_argument('--skip-kill', action='store_true', help='leave out the killed-worker check')
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'robustness.json')
    args = parser.parse_args(argv)
    criterion = RecoveryCriterion(horizon=args.horizon, dwell=min(1.0, 0.35 * args.horizon))
    spec = robustness.build_spec(samples=args.samples, tilts_deg=args.tilts, seed=args.seed, criterion=criterion,
                                 physics_step=args.physics_step)

    print(f'[bench_robustness] serial: {args.samples} samples x {len(args.tilts)} tilts', flush=True)
    reference, wall = timed(spec, args.chunk_samples)
    reference_json = json.dumps(robustness.summarize(spec, reference))
    runs = {'serial': {**throughput(spec, reference, wall), 'peak_rss_mib': round(peak_rss_mib(), 1)}}
    for workers in (1, 2):
        print(f'[bench_robustness] LocalCluster of {workers}', flush=True)
        runs[f'local_{workers}'] = on_cluster(spec, args.chunk_samples, workers, reference, reference_json)
    if not args.skip_kill:
        print('[bench_robustness] LocalCluster of 2, one worker killed at ~30 %', flush=True)
        runs['kill'] = kill_check(spec, args.chunk_samples, reference, reference_json)

    serial_rate = runs['serial']['simulations_per_s']
    ratios = {f'{name}_over_serial': round(run['simulations_per_s'] / serial_rate, 3)
              for name, run in runs.items() if name != 'serial'}
    document = {'machine': machine_description(),
                'settings': {'samples': args.samples, 'chunk_samples': args.chunk_samples, 'tilts_deg': args.tilts,
                             'seed': args.seed, 'horizon_s': args.horizon, 'physics_step_s': args.physics_step,
                             'parameter_set': spec.nominal_name, 'kill_at_fraction': KILL_AT},
                'runs': runs, 'throughput_ratios': ratios,
                'recovery_probability': json.loads(reference_json)['recovery_probability']}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=2) + '\n')
    print(f'{"run":>10} {"sims/s":>9} {"wall [s]":>9} {"ms/sample":>10} {"equal":>6}')
    for name, run in runs.items():
        print(f"{name:>10} {run['simulations_per_s']:>9.1f} {run['wall_s']:>9.2f} "
              f"{run['compute_ms_per_sample']:>10.2f} {str(run.get('equal_to_serial', '-')):>6}")
    for name, value in ratios.items():
        print(f'{name:>24} {value:>6}')
    if 'kill' in runs:
        print(f"killed worker pid {runs['kill']['killed'].get('pid')} after "
              f"{runs['kill']['killed'].get('after_tasks')}/{runs['kill']['killed'].get('of_tasks')} tasks; "
              f"result equal to serial: {runs['kill']['equal_to_serial']}")
    print(f'[bench_robustness] wrote {args.out}')
    return document


if __name__ == '__main__':
    main()
