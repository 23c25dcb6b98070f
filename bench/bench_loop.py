"""Loop latency and rate of the twin graph against a chain of trivial relays (issue 6, part 2).

    ./balbot run python bench/bench_loop.py [--rates 200 500 1000] [--duration 20] [--rounds 2]
                                            [--out bench/results/loop.json]

For each sensor rate, in one run, alternating for ``--rounds`` rounds of
``--duration`` s each (never two graphs at once: they would share the two
cores; alternating, a disturbance by other work on the machine hits all
alike; percentiles are pooled over the rounds, and each round's p99, max,
the load before it and the hypervisor's steal time during it are kept in
the JSON):

* **relays**: three ``bench/relay_node.py`` processes on ``rclpy.spin``'s
  default SingleThreadedExecutor, a source publishing sensor_msgs/Imu at the
  rate → relay → relay → back to the source: the floor the issue asks for;
* **relays_events**: the same on rclpy's EventsExecutor, the executor the
  balbot nodes spin on, so the ratio to it is what our own work costs;
* **balbot**: sim_node → kalman_node → lqr_node → sim_node, each in its own
  process with ``config/balbot.yaml``, the twin released (``hold_time`` −1,
  then ``sim/release`` once the whole chain runs) and balancing; with
  ``--held`` the twin stays held (no dynamics) and the controller still
  answers every sample, for latency alone.

All use ``qos_profile_sensor_data``. A probe
node in this process subscribes to the first topic (``imu/data_raw`` or
``relay/imu``) and the last (``wheel_torque`` or ``relay/end``) and matches
them by header stamp, which both chains carry. Times come from DDS, not from
the probe's callbacks, so its own executor adds nothing:

* **sensor-to-torque** = write time of the last message − write time of the
  first: two hops plus both nodes' work, up to the moment the controller
  (or the second relay) publishes;
* **round trip** = the probe's reception time of the last message − write
  time of the first: three hops, the third into the probe, where sim_node
  (or the source) receives the same sample in parallel.

Lost samples are first-topic samples without a matching last-topic sample.
Publication sequence numbers tell samples the probe itself missed apart from
samples the chain lost; sensor ticks the source skipped (its timer late by
more than half a period) show as stamp gaps and are reported apart. The
probe makes the sensor and torque publishers serve one more reader in both
graphs alike.
"""

import argparse
import json
import math
import os
import threading
import time
from pathlib import Path

import numpy as np
from machine import machine_description, sleep_overshoot

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = ROOT / 'config' / 'balbot.yaml'
WARMUP = 2.0  # s between the chain running and the measurement
DRAIN = 0.3  # s the probe keeps listening for last-topic samples after the window
STARTUP_TIMEOUT = 60.0  # s for discovery and the estimator's gyro calibration
PROBE_DEPTH = 1000  # the probe's queue: it must not be what drops samples
STALL_PROBE = 10.0  # s of bare 1 ms sleeps before and after the graphs (machine.sleep_overshoot)
POLL = 0.02  # s between the probe's takes (20 samples at 1 kHz, well within PROBE_DEPTH)


class LoopProbe:
    """Records (stamp, write time, reception time, sequence) of two topics, by DDS timestamps.

    The probe's subscriptions are never spun by an executor: a thread takes
    whatever has queued every ``POLL`` seconds, so the probe costs the graph
    under test little CPU, and since the times are DDS's, polling late does
    not change them. Diagnostics and the ``sim/release`` call go through a
    second, ordinarily spun node.
    """

    def __init__(self, first, first_type, last, last_type):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.rclpy = rclpy
        self.node = rclpy.create_node(f'bench_loop_probe_{os.getpid()}')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PROBE_DEPTH,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self.subscriptions = {
            'first': self.node.create_subscription(first_type, first, lambda _: None, qos, raw=True),
            'last': self.node.create_subscription(last_type, last, lambda _: None, qos, raw=True),
        }
        self.recording = {'first': False, 'last': False}
        self.samples = {'first': [], 'last': []}
        self.counts = {'first': 0, 'last': 0}
        self.diagnostics = {}
        self.operator = rclpy.create_node(f'bench_loop_operator_{os.getpid()}')
        self.operator.create_subscription(DiagnosticArray, 'diagnostics', self.on_diagnostics, 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.operator)
        self.running = True
        self.threads = [threading.Thread(target=self.poll, daemon=True),
                        threading.Thread(target=self.spin, daemon=True)]
        for thread in self.threads:
            thread.start()

    def poll(self):
        while self.running:
            time.sleep(POLL)
            for key, subscription in self.subscriptions.items():
                self.drain(key, subscription)

    def drain(self, key, subscription):
        with subscription.handle:
            while (taken := subscription.handle.take_message(subscription.msg_type, True)) is not None:
                serialized, info = taken
                self.counts[key] += 1
                if self.recording[key]:
                    # CDR: a 4-byte encapsulation header, then header.stamp as int32 sec, uint32 nanosec.
                    sec = int.from_bytes(serialized[4:8], 'little', signed=True)
                    nanosec = int.from_bytes(serialized[8:12], 'little')
                    self.samples[key].append((sec * 1_000_000_000 + nanosec, info['source_timestamp'],
                                              info['received_timestamp'], info['publication_sequence_number']))

    def on_diagnostics(self, array):
        for status in array.status:
            self.diagnostics[status.hardware_id or status.name] = {v.key: v.value for v in status.values}

    def spin(self):
        while self.running and self.rclpy.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def call_trigger(self, service, timeout=10.0):
        from std_srvs.srv import Trigger

        client = self.operator.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f'service {service} is not available')
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not future.done() or not future.result().success:
            raise RuntimeError(f'{service} failed')

    def close(self):
        self.running = False
        for thread in self.threads:
            thread.join(timeout=2.0)
        self.executor.shutdown()
        self.operator.destroy_node()
        self.node.destroy_node()


def start_relays(rate, executor='default'):
    """The floor: source → relay → relay → source, all trivial."""
    from balbot_sim.processes import NodeProcess

    chain = [('relay_source', {'rate': float(rate), 'output': 'relay/imu', 'input': 'relay/end'}),
             ('relay_a', {'input': 'relay/imu', 'output': 'relay/mid'}),
             ('relay_b', {'input': 'relay/mid', 'output': 'relay/end'})]
    return [NodeProcess('bench.relay_node', name=name, params={**params, 'executor': executor},
                        params_file=PARAMS_FILE)
            for name, params in chain]


def start_twin(rate):
    """sim_node → kalman_node → lqr_node → sim_node, the twin held until released."""
    from balbot_sim.processes import NodeProcess

    sim = {'rate': float(rate), 'physics_rate': float(max(1000, rate)), 'hold_time': -1.0,
           'initial_state': [0.0, math.radians(2.0), 0.0, 0.0]}
    return [NodeProcess('balbot_sim.sim_node', params=sim, params_file=PARAMS_FILE),
            NodeProcess('balbot_estimator.kalman_node', params_file=PARAMS_FILE),
            NodeProcess('balbot_controller.lqr_node', params={'autostart': True}, params_file=PARAMS_FILE)]


GRAPHS = {
    'relays': {'start': start_relays, 'first': 'relay/imu', 'last': 'relay/end'},
    'relays_events': {'start': lambda rate: start_relays(rate, 'events'), 'first': 'relay/imu', 'last': 'relay/end'},
    'balbot': {'start': start_twin, 'first': 'imu/data_raw', 'last': 'wheel_torque'},
}
FLOORS = ('relays', 'relays_events')  # the balbot graph's p99 is reported as a ratio to each


def twin_chain_running(probe):
    """The whole chain runs: the estimator publishes states, the controller answers them, the twin hears it.

    The twin's 'fresh' command alone is not enough: lqr_node's watchdog sends zero torque before the
    first state, and a twin released then falls (twin_demo's Operator waits the same way).
    """
    diagnostics = probe.diagnostics
    return (int(diagnostics.get('balbot_estimator', {}).get('states_published', 0)) >= 100
            and int(diagnostics.get('balbot_controller', {}).get('outputs', 0)) >= 100
            and diagnostics.get('balbot_sim', {}).get('command') == 'fresh')


def wait_until_running(probe, processes, graph):
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while probe.counts['last'] < 200 or (graph == 'balbot' and not twin_chain_running(probe)):
        if time.monotonic() > deadline or not all(p.alive() for p in processes):
            raise RuntimeError(f'{graph} chain did not run; logs: ' + ', '.join(str(p.log_path) for p in processes))
        time.sleep(0.1)


def cpu_seconds(pid):
    """User + system CPU time of a process so far [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def steal_seconds():
    """CPU time the hypervisor gave to other guests so far, all cores [s] (/proc/stat 'steal')."""
    fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
    return int(fields[8]) / os.sysconf('SC_CLK_TCK')


def run_graph(graph, rate, duration, held=False):
    """Start a graph, wait until it runs, record ``duration`` s; returns the round's records."""
    from sensor_msgs.msg import Imu, JointState

    spec = GRAPHS[graph]
    probe = LoopProbe(spec['first'], Imu, spec['last'], JointState if graph == 'balbot' else Imu)
    load = os.getloadavg()[0]
    processes = spec['start'](rate)
    try:
        wait_until_running(probe, processes, graph)
        if graph == 'balbot' and not held:
            probe.call_trigger('sim/release')
        time.sleep(WARMUP)
        cpu_before = [cpu_seconds(p.process.pid) for p in processes]
        steal_before = steal_seconds()
        probe.recording.update(first=True, last=True)
        time.sleep(duration)
        probe.recording['first'] = False
        cpu = [cpu_seconds(p.process.pid) - before for p, before in zip(processes, cpu_before, strict=True)]
        steal = steal_seconds() - steal_before
        time.sleep(DRAIN)
        probe.recording['last'] = False
        return {'first': list(probe.samples['first']), 'last': list(probe.samples['last']),
                'cpu_share': {p.module if graph == 'balbot' else f'relay_{i}': c / duration
                              for i, (p, c) in enumerate(zip(processes, cpu, strict=True))},
                'twin': twin_report(probe.diagnostics) if graph == 'balbot' else None,
                'load_average_before': round(load, 2), 'steal_s': round(steal, 2)}
    finally:
        for process in processes:
            process.stop()
        probe.close()


def twin_report(diagnostics):
    """What the nodes said about the run in their last diagnostics."""
    keep = {'balbot_sim': ('fallen', 'held', 'command', 'samples_missed'),
            'balbot_controller': ('saturated_share', 'outputs'), 'balbot_estimator': ('states_published',)}
    report = {}
    for hardware, keys in keep.items():
        values = diagnostics.get(hardware, {})
        report[hardware] = {k: v for k, v in values.items() if k in keys or k.startswith('rejected_')}
    return report


def sequence_gaps(sequences):
    """Samples missing between consecutive publication sequence numbers."""
    steps = np.diff(np.sort(np.asarray(sequences, dtype=np.int64)))
    return int(np.sum(steps[steps > 1] - 1))


def percentiles_ms(values_ns):
    values = np.asarray(values_ns, dtype=float) * 1e-6
    if values.size == 0:
        return {'p50': None, 'p99': None, 'max': None}
    return {'p50': round(float(np.percentile(values, 50)), 4), 'p99': round(float(np.percentile(values, 99)), 4),
            'max': round(float(values.max()), 4)}


def analyse_round(first, last, rate):
    """Latencies [ns] and counts of one round from the probe's records (see the module docstring)."""
    published = [sample[3] for sample in first]  # sequence numbers of everything the probe received
    by_stamp = {}
    for sample in sorted(first, key=lambda sample: sample[1]):
        by_stamp.setdefault(sample[0], sample)  # a stamp published twice counts once, from its first write
    first = sorted(by_stamp.values())
    last_by_stamp = {}
    for stamp, written, received, _ in last:
        last_by_stamp.setdefault(stamp, (written, received))
    to_torque, round_trip, lost = [], [], 0
    for stamp, written, _, _ in first:
        match = last_by_stamp.get(stamp)
        if match is None:
            lost += 1
            continue
        to_torque.append(match[0] - written)
        round_trip.append(match[1] - written)
    stamps = np.array([sample[0] for sample in first], dtype=np.int64)
    gaps = np.diff(stamps)
    return {
        'to_torque': to_torque, 'round_trip': round_trip,
        'samples': len(first),
        'lost_samples': lost,
        'probe_missed_first': sequence_gaps(published) if published else 0,
        'probe_missed_last': sequence_gaps([sample[3] for sample in last]) if last else 0,
        'last_without_first': sum(1 for stamp, *_ in last if stamps.size and stamps[0] <= stamp <= stamps[-1]
                                  and stamp not in by_stamp),
        'sensor_ticks_skipped': int(np.sum(np.maximum(np.round(gaps * rate * 1e-9) - 1, 0))) if gaps.size else 0,
        'duplicate_sensor_stamps': len(published) - len(first),
    }


COUNTS = ('samples', 'lost_samples', 'probe_missed_first', 'probe_missed_last', 'last_without_first',
          'sensor_ticks_skipped', 'duplicate_sensor_stamps')


def summarize(rounds, rate, duration):
    """Pooled percentiles and summed counts over the rounds of one graph at one rate."""
    analysed = [analyse_round(r['first'], r['last'], rate) for r in rounds]
    to_torque = [value for a in analysed for value in a['to_torque']]
    round_trip = [value for a in analysed for value in a['round_trip']]
    summary = {key: sum(a[key] for a in analysed) for key in COUNTS}
    summary.update(
        sensor_rate_hz=round(summary['samples'] / (duration * len(rounds)), 1),
        sensor_to_torque_ms=percentiles_ms(to_torque),
        round_trip_ms=percentiles_ms(round_trip),
        lost_share=round(summary['lost_samples'] / summary['samples'], 5) if summary['samples'] else None,
        cpu_share={name: round(float(np.mean([r['cpu_share'][name] for r in rounds])), 3)
                   for name in rounds[0]['cpu_share']},
        rounds=[{'load_average_before': r['load_average_before'], 'steal_s': r['steal_s'],
                 'round_trip_p99_ms': percentiles_ms(a['round_trip'])['p99'],
                 'round_trip_max_ms': percentiles_ms(a['round_trip'])['max'],
                 'sensor_to_torque_p99_ms': percentiles_ms(a['to_torque'])['p99'], 'lost_samples': a['lost_samples']}
                for r, a in zip(rounds, analysed, strict=True)],
    )
    if rounds[0]['twin'] is not None:
        summary['twin'] = [r['twin'] for r in rounds]
    return summary


def ratio(balbot, relays, key, stat):
    floor, value = relays[key][stat], balbot[key][stat]
    return round(value / floor, 3) if floor and value is not None else None


def add_ratios(row):
    """balbot's p99 over each floor's measured in the same run, ``p99_ratio_round_trip[_events]``."""
    for floor in FLOORS:
        if {floor, 'balbot'} <= row.keys():
            suffix = '' if floor == 'relays' else '_events'
            row[f'p99_ratio_round_trip{suffix}'] = ratio(row['balbot'], row[floor], 'round_trip_ms', 'p99')
            row[f'p99_ratio_sensor_to_torque{suffix}'] = ratio(row['balbot'], row[floor], 'sensor_to_torque_ms', 'p99')


def ratio_text(row):
    return ' / '.join(f'{row[key]:.2f}' if key in row else '-'
                      for key in ('p99_ratio_round_trip', 'p99_ratio_round_trip_events'))


def print_table(results):
    print(f'{"rate":>5} {"graph":>13} {"to torque p50/p99/max ms":>26} {"round trip p50/p99/max ms":>27} '
          f'{"lost":>5} {"skipped":>7} {"p99 ratio (default/events floor)":>33} {"twin":>5}')
    for rate, row in results.items():
        for graph in (g for g in GRAPHS if g in row):
            r = row[graph]
            t, rt = r['sensor_to_torque_ms'], r['round_trip_ms']
            ratios = ratio_text(row) if graph == 'balbot' else ''
            twins = [report.get('balbot_sim', {}) for report in r.get('twin', [])]
            twin_text = ('fell' if any(t.get('fallen') == 'True' for t in twins) else 'up') if twins else ''
            print(f'{rate:>5} {graph:>13} {t["p50"]:>8.3f}/{t["p99"]:.3f}/{t["max"]:.3f} '
                  f'{rt["p50"]:>10.3f}/{rt["p99"]:.3f}/{rt["max"]:.3f} {r["lost_samples"]:>5} '
                  f'{r["sensor_ticks_skipped"]:>7} {ratios:>33} {twin_text:>5}')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[200, 500, 1000], help='sensor rates [Hz]')
    parser.add_argument('--duration', type=float, default=20.0, help='seconds measured per graph, rate and round')
    parser.add_argument('--rounds', type=int, default=2, help='rounds per rate, relays and balbot alternating')
    parser.add_argument('--graphs', nargs='+', default=list(GRAPHS), choices=list(GRAPHS))
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'loop.json')
    parser.add_argument('--dump', type=Path, help='also save the raw probe records (.npz) here')
    parser.add_argument('--held', action='store_true',
                        help='keep the twin held (no dynamics): the controller still answers every sample')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get('PYTHONPATH')]))

    import rclpy

    rclpy.init()
    results = {}
    load_before = os.getloadavg()[0]
    stalls_before = sleep_overshoot(STALL_PROBE)
    try:
        for rate in args.rates:
            rounds = {graph: [] for graph in args.graphs}
            for index in range(args.rounds):  # alternate, so a disturbance hits both graphs alike
                for graph in args.graphs:
                    print(f'[bench_loop] {graph} at {rate:g} Hz for {args.duration:g} s, round {index + 1} '
                          f'(load {os.getloadavg()[0]:.2f})', flush=True)
                    rounds[graph].append(run_graph(graph, rate, args.duration, args.held))
                    if args.dump is not None:
                        args.dump.mkdir(parents=True, exist_ok=True)
                        np.savez(args.dump / f'{graph}_{rate:g}_{index}.npz',
                                 first=np.array(rounds[graph][-1]['first'], dtype=np.int64),
                                 last=np.array(rounds[graph][-1]['last'], dtype=np.int64))
            row = {graph: summarize(rounds[graph], rate, args.duration) for graph in args.graphs}
            add_ratios(row)
            results[f'{rate:g}'] = row
    finally:
        rclpy.try_shutdown()
    stalls = {'before': stalls_before, 'after': sleep_overshoot(STALL_PROBE)}
    document = {'machine': machine_description(), 'machine_stalls': stalls,
                'load_average_1min': {'before': load_before, 'after': os.getloadavg()[0]},
                'duration_s': args.duration, 'rounds': args.rounds,
                'twin': 'held' if args.held else 'released, balancing',
                'results': results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=2) + '\n')
    print_table(results)
    print(f'[bench_loop] wrote {args.out}')
    return document


if __name__ == '__main__':
    main()
