"""Loop latency and rate of the twin graph against a chain of trivial relays (issues 6 and 14).

    ./balbot run python bench/bench_loop.py [--rates 200 500 1000] [--duration 20] [--rounds 2]
                                            [--graphs relays relays_events balbot main_job
                                                      relays_twin_shape]
                                            [--realtime {on,off,twin-off}] [--floor-wakeup-limit]
                                            [--held] [--dump DIR]
                                            [--out bench/results/loop.json]

For each sensor rate, in one run, alternating for ``--rounds`` rounds of
``--duration`` s each (never two graphs at once: they would share the two
cores; alternating, a disturbance by other work on the machine hits all
alike; percentiles are pooled over the rounds, and each round's p99, max,
the load before it and the hypervisor's steal time during it are kept in
the JSON):

* **relays**: three ``bench/relay_node.py`` processes on ``rclpy.spin``'s
  default SingleThreadedExecutor, a source publishing sensor_msgs/Imu at the
  rate → relay → relay → back to the source: the floor issue 6 asked for;
* **relays_events**: the same on rclpy's EventsExecutor, the executor the
  balbot nodes spin on, so the ratio to it is what our own work costs;
* **relays_twin_shape** (only when named in ``--graphs``): relays_events
  with the twin's shape, the source also publishing a JointState just before
  each Imu and the first relay taking it, as kalman_node takes
  ``joint_states`` beside ``imu/data_raw``: what the second input costs
  the floor (``p99_ratio_to_twin_shape_floor``);
* **balbot**: sim_node → kalman_node → lqr_node → sim_node, each in its own
  process with ``config/balbot.yaml``; the twin starts held (sim_node's
  default), is released (``sim/release``) once the controller is in the loop
  by the project's readiness contract (:mod:`balbot_node.readiness`), and
  balances; with ``--held`` it stays held (no dynamics) and the controller
  still answers every sample, for latency alone;
* **main_job**: what ``./balbot twin`` runs (:mod:`balbot_bringup.twin_demo`):
  the balbot graph plus ``balbot_analysis.recorder_node`` recording all its
  default topics to a temporary directory, and the probe (below) also
  subscribed to ``imu/data`` and ``sim/state`` as a user watching would be
  (subscriptions that only count what arrives; ``watched`` in the JSON).

**Headline** (issue 14, its definition): each twin graph's p99
sensor-to-torque over the EventsExecutor relays' p99 sensor-to-torque
measured in the same run (``p99_ratio_to_events_floor``), beside its lost
samples; ``p99_ratio_to_default_floor``, over the default-executor relays,
is kept as context. Both ratios are also given for the round trip, whose
last hop ends in the probe: with the loop under SCHED_FIFO and the probe at
normal priority, that hop measures how long the probe's process waits for a
core, not the loop.

All publish with ``qos_profile_sensor_data``; the relays also read with it
(the floor as issue 6 defined it), the balbot nodes read the loop with keep
last 50 (``interface.QOS_SENSOR_STREAM``). A probe node in this process
subscribes to the first topic (``imu/data_raw`` or ``relay/imu``) and the
last (``wheel_torque`` or ``relay/end``) and matches them by header stamp,
which both chains carry. Times come from DDS, not from the probe's
callbacks, so its own executor adds nothing:

* **sensor-to-torque** = write time of the last message − write time of the
  first: two hops plus both nodes' work, up to the moment the controller
  (or the second relay) publishes;
* **round trip** = the probe's reception time of the last message − write
  time of the first: three hops, the third into the probe, where sim_node
  (or the source) receives the same sample in parallel.

Lost samples are first-topic samples without a matching last-topic sample
that the chain provably never sent: publication sequence numbers show where
the probe itself missed last-topic messages, and a sample whose answer could
be one of those (its stamp between the two answers around such a gap;
answers come in stamp order) is counted as *unknown*, not lost. Answers
are kept from before the window opens, so that the window's first samples
cannot lose theirs to the opening (:class:`ProbeRecords`). Sensor ticks
the source skipped (its timer late by
more than half a period) show as stamp gaps and are reported apart. The
probe makes the sensor and torque publishers serve one more reader in all
graphs alike.

Readiness and the release go through a :class:`balbot_node.client.GraphClient`
(its node spins in its own thread) and a
:class:`balbot_node.readiness.ReadinessMonitor`, which is closed (its
subscriptions destroyed) before the warm-up, so that it adds no load to the
measured window; a startup that times out says which link is missing. The
client keeps one subscription, ``diagnostics`` (1 Hz per node), from which
each twin round records:

* ``controller_latency``: lqr_node's own ``latency_p50/p99/max`` [ms] and
  ``latency_samples`` (``balbot_model.interface.KEY_LATENCY_*``) from its
  first diagnostics after the window. They are cumulative since the node
  started, so they include the readiness wait and the warm-up
  (``latency_samples_before_window`` says how many samples came before
  the window) and up to a second after it;
* ``realtime``: the scheduling sim_node, kalman_node and lqr_node report
  (``KEY_REALTIME``). ``--realtime off`` starts them with
  ``realtime_priority:=0`` (``-p <node>:realtime_priority:=0``: no
  SCHED_FIFO, no mlockall, no CPU wake-up limit), so the same benchmark
  measures the loop both ways; ``on`` (the default) leaves
  ``config/balbot.yaml``'s priorities; ``twin-off`` starts only sim_node at
  normal priority, kalman_node and lqr_node under SCHED_FIFO as on the
  robot (where the drivers' own work is small and the twin's physics and
  three publishes are not there). The probe, the relays and the recorder
  always run at normal priority. A robot file that gives the loop nodes a
  CPU wake-up limit (``max_wakeup_latency`` ≥ 0, docs/robot.md, "Real-time
  scheduling"; not the default since 2026-12-19) makes every process wake
  as fast while it is held, the probe and the recorder too; run such a file
  with ``--floor-wakeup-limit``, and the bench holds the same limit itself
  in a floor's round, where no loop node runs (``hold_wakeup_latency``; not
  with ``--realtime off``): the ratio is then the loop's own cost against
  relays that wake as fast, not the idle states' wake-up.

Per-node CPU: each process's user + system CPU seconds over the window
divided by the samples sent in it (first-topic publication sequence
numbers) is ``cpu_us_per_sample``, keyed by node (sim_node, kalman_node,
lqr_node, recorder; relay_source, relay_a, relay_b); for the relays,
``cpu_us_per_hop`` is relay_a's and relay_b's mean, the cost of one
trivial receive-and-republish.
"""

import argparse
import json
import math
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from machine import machine_description, sleep_overshoot

from balbot_model import interface
from balbot_model.realtime import freeze_start_up_objects, hold_wakeup_latency
from balbot_node.errors import GraphError, NotReadyError
from balbot_node.share import robot_file

ROOT = Path(__file__).resolve().parents[1]
PARAMS_FILE = robot_file()
WARMUP = 2.0  # s between the chain running and the measurement
DRAIN = 0.3  # s the probe keeps listening for last-topic samples after the window
STARTUP_TIMEOUT = 60.0  # s for discovery and the estimator's gyro calibration
DIAGNOSTICS_WAIT = 3.0  # s for each loop node's first diagnostics (1 Hz) after the window
PROBE_DEPTH = 1000  # the probe's queue: it must not be what drops samples
STALL_PROBE = 10.0  # s of bare 1 ms sleeps before and after the graphs (machine.sleep_overshoot)
POLL = 0.02  # s between the probe's takes (20 samples at 1 kHz, well within PROBE_DEPTH)
RELAYS_RUNNING = 200  # relay/end messages that prove the relay chain runs
LOOP_NODES = {interface.HARDWARE_SIM: 'sim_node', interface.HARDWARE_ESTIMATOR: 'kalman_node',
              interface.HARDWARE_CONTROLLER: 'lqr_node'}


class ProbeRecords:
    """What the probe keeps of each message it takes, and the measurement window.

    Last-topic answers are kept from the start, not from the window's
    opening. The probe takes its two queues one after the other, so a window
    opened between those takes, or while a backlog drains, kept samples taken
    just after the opening and dropped their answers taken just before it:
    such samples counted as lost. In three lossy 1 kHz main-job runs traced
    with ftrace, the lost samples were the window's first 11, 23 and 60 while
    lqr_node ran normally. Answers from before the window are only matched
    against, never counted: ``analyse_round`` starts from the first topic.
    """

    def __init__(self):
        self.recording = {'first': False, 'last': True}
        self.samples = {'first': [], 'last': []}
        self.counts = {'first': 0, 'last': 0}

    def open_window(self):
        self.recording['first'] = True

    def close_window(self):
        """No more first-topic samples; answers are still kept (the DRAIN after the window)."""
        self.recording['first'] = False

    def stop(self):
        self.recording['last'] = False

    def take(self, key, serialized, info):
        self.counts[key] += 1
        if self.recording[key]:
            # CDR: a 4-byte encapsulation header, then header.stamp as int32 sec, uint32 nanosec.
            sec = int.from_bytes(serialized[4:8], 'little', signed=True)
            nanosec = int.from_bytes(serialized[8:12], 'little')
            self.samples[key].append((sec * 1_000_000_000 + nanosec, info['source_timestamp'],
                                      info['received_timestamp'], info['publication_sequence_number']))


class LoopProbe:
    """Records (stamp, write time, reception time, sequence) of two topics, by DDS timestamps.

    The probe's subscriptions are never spun by an executor: a thread takes
    whatever has queued every ``POLL`` seconds, so the probe costs the graph
    under test little CPU, and since the times are DDS's, polling late does
    not change them. ``watch`` topics ({topic: message type}) are taken the
    same way and only counted (``watched``, while the window is recorded).
    Diagnostics and the ``sim/release`` call go through a GraphClient, not
    through this node.
    """

    def __init__(self, first, first_type, last, last_type, watch=None):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node = rclpy.create_node(f'bench_loop_probe_{os.getpid()}')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PROBE_DEPTH,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self.subscriptions = {
            'first': self.node.create_subscription(first_type, first, lambda _: None, qos, raw=True),
            'last': self.node.create_subscription(last_type, last, lambda _: None, qos, raw=True),
        }
        self.watching = {topic: self.node.create_subscription(kind, topic, lambda _: None, qos, raw=True)
                         for topic, kind in (watch or {}).items()}
        self.records = ProbeRecords()
        self.watched = dict.fromkeys(self.watching, 0)
        self.running = True
        self.thread = threading.Thread(target=self.poll, daemon=True)
        self.thread.start()

    def poll(self):
        while self.running:
            time.sleep(POLL)
            for key, subscription in self.subscriptions.items():
                self.drain(key, subscription)
            for topic, subscription in self.watching.items():
                self.count(topic, subscription)

    def drain(self, key, subscription):
        with subscription.handle:
            while (taken := subscription.handle.take_message(subscription.msg_type, True)) is not None:
                self.records.take(key, *taken)

    def count(self, topic, subscription):
        with subscription.handle:
            while subscription.handle.take_message(subscription.msg_type, True) is not None:
                if self.records.recording['first']:
                    self.watched[topic] += 1

    def close(self):
        self.running = False
        self.thread.join(timeout=2.0)
        self.node.destroy_node()


class Diagnostics:
    """The latest ``diagnostics`` values of each hardware id, and when they arrived, on a GraphClient's node."""

    def __init__(self, client):
        from diagnostic_msgs.msg import DiagnosticArray

        self.latest = {}  # hardware id -> (monotonic arrival [s], {key: value})
        client.node.create_subscription(DiagnosticArray, interface.TOPIC_DIAGNOSTICS, self.on_message, 50)

    def on_message(self, array):
        arrived = time.monotonic()
        for status in array.status:
            self.latest[status.hardware_id or status.name] = (arrived, {v.key: v.value for v in status.values})

    def values(self, hardware_id):
        return self.latest.get(hardware_id, (None, {}))[1]

    def snapshot(self):
        return {hardware_id: values for hardware_id, (_, values) in list(self.latest.items())}

    def wait_newer(self, since, hardware_ids, timeout):
        """Until each of ``hardware_ids`` has reported after ``since`` (monotonic [s]); False on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(self.latest.get(h, (-math.inf, None))[0] > since for h in hardware_ids):
                return True
            time.sleep(0.02)
        return False


def start_relays(rate, executor='default', side_topic='', **_):
    """The floor: source → relay → relay → source, all trivial; {node name: process}.

    With ``side_topic``, the source also publishes encoders on it and relay_a takes them (the twin's shape).
    """
    from balbot_node.processes import NodeProcess

    side = {'side_topic': side_topic} if side_topic else {}  # an empty string is no `-p` value
    chain = [('relay_source', {'rate': float(rate), 'output': 'relay/imu', 'input': 'relay/end', **side}),
             ('relay_a', {'input': 'relay/imu', 'output': 'relay/mid', **side}),
             ('relay_b', {'input': 'relay/mid', 'output': 'relay/end'})]
    return {name: NodeProcess('bench.relay_node', name=name, params={**params, 'executor': executor},
                              params_file=PARAMS_FILE)
            for name, params in chain}


REALTIME_MODES = ('on', 'off', 'twin-off')


def start_twin(rate, realtime='on', **_):
    """sim_node → kalman_node → lqr_node → sim_node, the twin held (its default) until released."""
    from balbot_node.processes import NodeProcess

    def scheduling(node):
        # Scoped to the node: a bare `-p realtime_priority:=0` lands in "/**", which the robot file's
        # "/**/<node>" entry overrides (rclpy applies the matching entries in order, the file's first).
        normal = realtime == 'off' or (realtime == 'twin-off' and node == 'sim_node')
        return {f'{node}:realtime_priority': 0} if normal else {}

    sim = {'rate': float(rate), 'physics_rate': float(max(1000, rate)),
           'initial_state': [0.0, math.radians(2.0), 0.0, 0.0], **scheduling('sim_node')}
    return {'sim_node': NodeProcess('balbot_sim.sim_node', params=sim, params_file=PARAMS_FILE),
            # The estimator rejects samples closer than half the robot's 5 ms period (balbot_model.topic_writers):
            # at a faster sensor rate, half that rate's period.
            'kalman_node': NodeProcess('balbot_estimator.kalman_node',
                                       params={'min_sample_spacing': 0.5 / rate, **scheduling('kalman_node')},
                                       params_file=PARAMS_FILE),
            'lqr_node': NodeProcess('balbot_controller.lqr_node', params={'autostart': True, **scheduling('lqr_node')},
                                    params_file=PARAMS_FILE)}


def start_main_job(rate, realtime='on', scratch=None, **_):
    """``./balbot twin``'s graph: the twin's loop plus the recorder, started first as twin_demo does."""
    from balbot_node.processes import NodeProcess

    recorder = NodeProcess('balbot_analysis.recorder_node', params={'output': str(Path(scratch) / 'bag')},
                           params_file=PARAMS_FILE)
    return {**start_twin(rate, realtime), 'recorder': recorder}


GRAPHS = {
    'relays': {'start': start_relays, 'first': 'relay/imu', 'last': 'relay/end', 'twin': False},
    'relays_events': {'start': lambda rate, **_: start_relays(rate, 'events'), 'first': 'relay/imu',
                      'last': 'relay/end', 'twin': False},
    'relays_twin_shape': {'start': lambda rate, **_: start_relays(rate, 'events', 'relay/joints'),
                          'first': 'relay/imu', 'last': 'relay/end', 'twin': False},
    'balbot': {'start': start_twin, 'first': interface.TOPIC_IMU_RAW, 'last': interface.TOPIC_WHEEL_TORQUE,
               'twin': True},
    'main_job': {'start': start_main_job, 'first': interface.TOPIC_IMU_RAW, 'last': interface.TOPIC_WHEEL_TORQUE,
                 'twin': True, 'watch': {interface.TOPIC_IMU_FILTERED: 'Imu', interface.TOPIC_SIM_STATE: 'JointState'}},
}
DEFAULT_GRAPHS = [graph for graph in GRAPHS if graph != 'relays_twin_shape']  # that one on request
TWINS = tuple(graph for graph, spec in GRAPHS.items() if spec['twin'])
# Each twin graph's p99 over each floor's, the headline (issue 14) first.
FLOORS = {'p99_ratio_to_events_floor': 'relays_events', 'p99_ratio_to_default_floor': 'relays',
          'p99_ratio_to_twin_shape_floor': 'relays_twin_shape'}


def message_type(name):
    import sensor_msgs.msg

    return getattr(sensor_msgs.msg, name)


def wait_for_relays(probe, processes):
    """Until ``RELAYS_RUNNING`` messages came back around the relay chain."""
    from balbot_node.client import wait_until

    dead = []

    def running_or_dead():
        dead[:] = [p for p in processes if not p.alive()]
        return bool(dead) or probe.records.counts['last'] >= RELAYS_RUNNING

    logs = ', '.join(str(p.log_path) for p in processes)
    try:
        wait_until(running_or_dead, STARTUP_TIMEOUT,
                   lambda: f'relay chain did not run: {probe.records.counts["last"]} of {RELAYS_RUNNING} on relay/end')
    except TimeoutError as error:
        raise NotReadyError(f'{error}; node logs: {logs}') from None
    if dead:
        raise NotReadyError(f'relay node exited: {", ".join(str(p.log_path) for p in dead)}')


def wait_for_loop(client, processes):
    """Until the controller is in the loop (the readiness contract), then stop listening.

    :param processes: {node name: NodeProcess}, as the graph's start function returns them.

    :raises NotReadyError: naming the missing link, after ``STARTUP_TIMEOUT``.
    """
    from balbot_analysis.recording import twin_topics
    from balbot_node.readiness import LoopReadiness, ReadinessMonitor

    # With the recorder (main_job), released once it records every topic, as twin_demo does.
    recorded = [client.resolve(topic) for topic in twin_topics()] if 'recorder' in processes else []
    monitor = ReadinessMonitor(client, readiness=LoopReadiness(recorded=recorded))
    try:
        monitor.wait(STARTUP_TIMEOUT, list(processes.values()))
    finally:
        monitor.close()  # its state and torque subscriptions must not load the measured window


def release(client):
    response = client.trigger(interface.SERVICE_SIM_RELEASE)
    if not response.success:
        raise GraphError(f'{interface.SERVICE_SIM_RELEASE} refused: {response.message}')


def cpu_seconds(pid):
    """User + system CPU time of a process so far [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def steal_seconds():
    """CPU time the hypervisor gave to other guests so far, all cores [s] (/proc/stat 'steal')."""
    fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
    return int(fields[8]) / os.sysconf('SC_CLK_TCK')


def can_hold_wakeup_limit():
    """Whether this user may hold the CPU wake-up limit; if not, the loop nodes may not either."""
    try:
        os.close(hold_wakeup_latency(0.0))
    except OSError as error:
        print(f'[bench_loop] the relays run without a CPU wake-up limit: {error}', flush=True)
        return False
    return True


def run_graph(graph, rate, duration, held=False, realtime='on', floor_wakeup_limit=False):
    """Start a graph, wait until it runs, record ``duration`` s; returns the round's records."""
    spec = GRAPHS[graph]
    # With floor_wakeup_limit (loop nodes configured to hold a CPU wake-up limit of 0, docs/robot.md, "Real-time
    # scheduling") the bench holds the same for a floor's round.
    wakeup_limit = hold_wakeup_latency(0.0) if floor_wakeup_limit and not spec['twin'] else None
    watch = {topic: message_type(kind) for topic, kind in spec.get('watch', {}).items()}
    probe = LoopProbe(spec['first'], message_type('Imu'), spec['last'],
                      message_type('JointState' if spec['twin'] else 'Imu'), watch)
    client = diagnostics = None
    load = os.getloadavg()[0]
    scratch = tempfile.TemporaryDirectory(prefix='bench_loop_')
    processes = {}
    try:
        if spec['twin']:
            from balbot_node.client import GraphClient

            client = GraphClient('bench_loop_operator')
            diagnostics = Diagnostics(client)
        processes = spec['start'](rate, realtime=realtime, scratch=scratch.name)
        if spec['twin']:
            wait_for_loop(client, processes)
            if not held:
                release(client)
        else:
            wait_for_relays(probe, list(processes.values()))
        time.sleep(WARMUP)
        latency_samples_before = diagnostics.values(interface.HARDWARE_CONTROLLER).get(
            interface.KEY_LATENCY_SAMPLES) if diagnostics else None
        cpu_before = {name: cpu_seconds(p.process.pid) for name, p in processes.items()}
        steal_before = steal_seconds()
        # As every node does before it spins: a full collection walking the bench's own objects once held
        # the probe's thread for 0.7 s, so the probe missed torques and counted their samples unknown.
        freeze_start_up_objects()
        probe.records.open_window()
        time.sleep(duration)
        probe.records.close_window()
        cpu = {name: cpu_seconds(p.process.pid) - before for (name, p), before
               in zip(processes.items(), cpu_before.values(), strict=True)}
        steal = steal_seconds() - steal_before
        window_end = time.monotonic()
        time.sleep(DRAIN)
        probe.records.stop()
        samples = probe.records.samples
        record = {'first': list(samples['first']), 'last': list(samples['last']), 'cpu_s': cpu,
                  'watched': dict(probe.watched), 'load_average_before': round(load, 2), 'steal_s': round(steal, 2)}
        if diagnostics is not None:
            fresh = diagnostics.wait_newer(window_end, LOOP_NODES, DIAGNOSTICS_WAIT)
            reported = diagnostics.snapshot()
            record.update(twin=twin_report(reported),
                          controller_latency=controller_latency(reported.get(interface.HARDWARE_CONTROLLER, {}),
                                                                latency_samples_before, fresh),
                          realtime={node: reported.get(hardware, {}).get(interface.KEY_REALTIME)
                                    for hardware, node in LOOP_NODES.items()})
        return record
    finally:
        stop_graph(processes)
        if client is not None:
            client.close()
        probe.close()
        scratch.cleanup()
        if wakeup_limit is not None:
            os.close(wakeup_limit)


def stop_graph(processes):
    """Stop a graph's {node name: NodeProcess}; the recorder last, as twin_demo does: it closes the bag."""
    for name, process in processes.items():
        if name != 'recorder':
            process.stop()
    if 'recorder' in processes:
        processes['recorder'].stop()


def twin_report(diagnostics):
    """What the nodes said about the run in their last diagnostics."""
    keep = {interface.HARDWARE_SIM: ('fallen', 'held', 'command', 'samples_missed'),
            interface.HARDWARE_CONTROLLER: ('saturated_share', 'outputs'),
            interface.HARDWARE_ESTIMATOR: ('states_published',)}
    report = {}
    for hardware, keys in keep.items():
        values = diagnostics.get(hardware, {})
        report[hardware] = {k: v for k, v in values.items() if k in keys or k.startswith('rejected_')}
    if interface.HARDWARE_RECORDER in diagnostics:
        report['recorder'] = dict(diagnostics[interface.HARDWARE_RECORDER])
    return report


def controller_latency(values, samples_before, fresh):
    """lqr_node's own sensor-to-torque latency [ms], cumulative since it started (module docstring)."""

    def number(key, scale=1e3):
        try:
            value = float(values[key])
        except (KeyError, ValueError):
            return None
        return round(value * scale, 4) if math.isfinite(value) else None

    samples = number(interface.KEY_LATENCY_SAMPLES, 1)
    return {'latency_p50_ms': number(interface.KEY_LATENCY_P50), 'latency_p99_ms': number(interface.KEY_LATENCY_P99),
            'latency_max_ms': number(interface.KEY_LATENCY_MAX),
            'latency_samples': None if samples is None else int(samples),
            'latency_samples_before_window': None if samples_before is None else int(float(samples_before)),
            'reported_after_window': fresh}


def sequence_gaps(sequences):
    """Samples missing between consecutive publication sequence numbers."""
    steps = np.diff(np.sort(np.asarray(sequences, dtype=np.int64)))
    return int(np.sum(steps[steps > 1] - 1))


def probe_gap_windows(last, answered):
    """Stamp intervals (lo, hi) in which the probe itself missed last-topic messages.

    ``last`` are the last topic's records, ``answered`` the stamps among them that answer a
    first-topic sample. Answers come in stamp order (each node takes its input in order), so
    answers the probe missed between two it received carry stamps strictly between those two;
    bridged outputs (other stamps) are skipped as brackets.
    """
    by_sequence = sorted(last, key=lambda record: record[3])
    windows, previous_answer, gap_open = [], -math.inf, False
    for before, after in zip([None, *by_sequence], by_sequence, strict=False):
        if before is not None and after[3] - before[3] > 1:
            gap_open = True
        if after[0] in answered:
            if gap_open:
                windows.append((previous_answer, after[0]))
                gap_open = False
            previous_answer = after[0]
    if gap_open:
        windows.append((previous_answer, math.inf))
    return windows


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
    windows = probe_gap_windows(last, {stamp for stamp, *_ in first} & last_by_stamp.keys())
    to_torque, round_trip, lost, unknown = [], [], 0, 0
    for stamp, written, _, _ in first:
        match = last_by_stamp.get(stamp)
        if match is None:
            if any(lo < stamp < hi for lo, hi in windows):
                unknown += 1  # its answer may be one of those the probe missed
            else:
                lost += 1
            continue
        to_torque.append(match[0] - written)
        round_trip.append(match[1] - written)
    stamps = np.array([sample[0] for sample in first], dtype=np.int64)
    gaps = np.diff(stamps)
    return {
        'to_torque': to_torque, 'round_trip': round_trip,
        'samples': len(first),
        'samples_sent': max(published) - min(published) + 1 if published else 0,
        'lost_samples': lost,
        'unknown_samples': unknown,
        'probe_missed_first': sequence_gaps(published) if published else 0,
        'probe_missed_last': sequence_gaps([sample[3] for sample in last]) if last else 0,
        'last_without_first': sum(1 for stamp, *_ in last if stamps.size and stamps[0] <= stamp <= stamps[-1]
                                  and stamp not in by_stamp),
        'sensor_ticks_skipped': int(np.sum(np.maximum(np.round(gaps * rate * 1e-9) - 1, 0))) if gaps.size else 0,
        'duplicate_sensor_stamps': len(published) - len(first),
    }


COUNTS = ('samples', 'samples_sent', 'lost_samples', 'unknown_samples', 'probe_missed_first', 'probe_missed_last',
          'last_without_first', 'sensor_ticks_skipped', 'duplicate_sensor_stamps')


def us_per_sample(cpu_s, samples):
    return {name: round(seconds / samples * 1e6, 2) if samples else None for name, seconds in cpu_s.items()}


def summarize(rounds, rate, duration):
    """Pooled percentiles and summed counts over the rounds of one graph at one rate."""
    analysed = [analyse_round(r['first'], r['last'], rate) for r in rounds]
    to_torque = [value for a in analysed for value in a['to_torque']]
    round_trip = [value for a in analysed for value in a['round_trip']]
    summary = {key: sum(a[key] for a in analysed) for key in COUNTS}
    names = list(rounds[0]['cpu_s'])
    cpu_total = {name: sum(r['cpu_s'][name] for r in rounds) for name in names}
    per_sample = us_per_sample(cpu_total, summary['samples_sent'])
    summary.update(
        sensor_rate_hz=round(summary['samples'] / (duration * len(rounds)), 1),
        sensor_to_torque_ms=percentiles_ms(to_torque),
        round_trip_ms=percentiles_ms(round_trip),
        lost_share=round(summary['lost_samples'] / summary['samples'], 5) if summary['samples'] else None,
        cpu_share={name: round(cpu_total[name] / (duration * len(rounds)), 3) for name in names},
        cpu_us_per_sample=per_sample,
        cpu_us_per_sample_total=(round(sum(cpu_total.values()) / summary['samples_sent'] * 1e6, 2)
                                 if summary['samples_sent'] else None),
    )
    if {'relay_a', 'relay_b'} <= per_sample.keys() and per_sample['relay_a'] is not None:
        summary['cpu_us_per_hop'] = round((per_sample['relay_a'] + per_sample['relay_b']) / 2, 2)
    if rounds[0]['watched']:
        summary['watched_rate_hz'] = {topic: round(sum(r['watched'][topic] for r in rounds) / (duration * len(rounds)),
                                                   1) for topic in rounds[0]['watched']}
    summary['rounds'] = []
    for r, a in zip(rounds, analysed, strict=True):
        entry = {'load_average_before': r['load_average_before'], 'steal_s': r['steal_s'],
                 'round_trip_p99_ms': percentiles_ms(a['round_trip'])['p99'],
                 'round_trip_max_ms': percentiles_ms(a['round_trip'])['max'],
                 'sensor_to_torque_p99_ms': percentiles_ms(a['to_torque'])['p99'], 'lost_samples': a['lost_samples'],
                 'unknown_samples': a['unknown_samples'],
                 'cpu_us_per_sample': us_per_sample(r['cpu_s'], a['samples_sent'])}
        if r['watched']:
            entry['watched'] = r['watched']
        for key in ('controller_latency', 'realtime'):
            if key in r:
                entry[key] = r[key]
        summary['rounds'].append(entry)
    if 'twin' in rounds[0]:
        summary['twin'] = [r['twin'] for r in rounds]
    return summary


def ratio(graph, floor, key):
    floor_p99, value = floor[key]['p99'], graph[key]['p99']
    return round(value / floor_p99, 3) if floor_p99 and value is not None else None


def add_ratios(row):
    """Each twin graph's p99 over each floor's measured in the same run, first in its summary (FLOORS)."""
    for graph in TWINS:
        if graph not in row:
            continue
        ratios = {name: {'round_trip': ratio(row[graph], row[floor], 'round_trip_ms'),
                         'sensor_to_torque': ratio(row[graph], row[floor], 'sensor_to_torque_ms')}
                  for name, floor in FLOORS.items() if floor in row}
        row[graph] = {**ratios, **row[graph]}


def headline(results):
    """{rate: {twin graph: {p99 sensor-to-torque / relays_events', lost samples}}}."""
    return {rate: {graph: {'p99_ratio_to_events_floor': row[graph]['p99_ratio_to_events_floor']['sensor_to_torque'],
                           'lost_samples': row[graph]['lost_samples'],
                           'unknown_samples': row[graph]['unknown_samples']}
                   for graph in TWINS if 'p99_ratio_to_events_floor' in row.get(graph, {})}
            for rate, row in results.items()}


def ratio_text(summary, name):
    ratios = summary.get(name, {})
    if 'sensor_to_torque' not in ratios:
        return '-'
    return f'{ratios["sensor_to_torque"]:.2f} ({ratios["round_trip"]:.2f})'


def print_table(results):
    print(f'{"rate":>5} {"graph":>13} {"to torque p50/p99/max ms":>26} {"round trip p50/p99/max ms":>27} '
          f'{"lost":>5} {"unknown":>7} {"skipped":>7} {"p99 ratio to events floor":>25} {"to default floor":>16} '
          f'{"twin":>5}')
    for rate, row in results.items():
        for graph in (g for g in GRAPHS if g in row):
            r = row[graph]
            t, rt = r['sensor_to_torque_ms'], r['round_trip_ms']
            twin = graph in TWINS
            twins = [report.get(interface.HARDWARE_SIM, {}) for report in r.get('twin', [])]
            twin_text = ('fell' if any(t.get('fallen') == 'True' for t in twins) else 'up') if twins else ''
            print(f'{rate:>5} {graph:>13} {fmt(t["p50"]):>8}/{fmt(t["p99"])}/{fmt(t["max"])} '
                  f'{fmt(rt["p50"]):>10}/{fmt(rt["p99"])}/{fmt(rt["max"])} {r["lost_samples"]:>5} '
                  f'{r["unknown_samples"]:>7} {r["sensor_ticks_skipped"]:>7} '
                  f'{ratio_text(r, "p99_ratio_to_events_floor") if twin else "":>25} '
                  f'{ratio_text(r, "p99_ratio_to_default_floor") if twin else "":>16} {twin_text:>5}')
    print('(p99 ratios over the floor\'s in the same run: sensor-to-torque (round trip); '
          'the headline is sensor-to-torque to the events floor)')
    print(f'\n{"rate":>5} {"graph":>13}  CPU µs per sample sent, per process | total | relay µs per hop')
    for rate, row in results.items():
        for graph in (g for g in GRAPHS if g in row):
            r = row[graph]
            nodes = '  '.join(f'{name} {fmt(value, 1)}' for name, value in r['cpu_us_per_sample'].items())
            hop = f' | hop {fmt(r["cpu_us_per_hop"], 1)}' if 'cpu_us_per_hop' in r else ''
            print(f'{rate:>5} {graph:>13}  {nodes} | total {fmt(r["cpu_us_per_sample_total"], 1)}{hop}')
    twin_rows = [(rate, graph, index, entry) for rate, row in results.items() for graph in TWINS if graph in row
                 for index, entry in enumerate(row[graph]['rounds'])]
    if twin_rows:
        print(f'\n{"rate":>5} {"graph":>13} {"round":>5}  lqr_node latency p50/p99/max ms (samples; before window), '
              'since its start | realtime sim_node / kalman_node / lqr_node')
        for rate, graph, index, entry in twin_rows:
            latency = entry.get('controller_latency', {})
            realtime = ' / '.join(str(entry.get('realtime', {}).get(node)) for node in LOOP_NODES.values())
            print(f'{rate:>5} {graph:>13} {index + 1:>5}  {fmt(latency.get("latency_p50_ms"))}/'
                  f'{fmt(latency.get("latency_p99_ms"))}/{fmt(latency.get("latency_max_ms"))} '
                  f'({latency.get("latency_samples")}; {latency.get("latency_samples_before_window")}) | {realtime}')


def fmt(value, digits=3):
    return '-' if value is None else f'{value:.{digits}f}'


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[200, 500, 1000], help='sensor rates [Hz]')
    parser.add_argument('--duration', type=float, default=20.0, help='seconds measured per graph, rate and round')
    parser.add_argument('--rounds', type=int, default=2, help='rounds per rate, the graphs alternating')
    parser.add_argument('--graphs', nargs='+', default=DEFAULT_GRAPHS, choices=list(GRAPHS))
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'loop.json')
    parser.add_argument('--dump', type=Path, help='also save the raw probe records (.npz) here')
    parser.add_argument('--held', action='store_true',
                        help='keep the twin held (no dynamics): the controller still answers every sample')
    parser.add_argument('--realtime', choices=REALTIME_MODES, default='on',
                        help='off starts sim_node, kalman_node and lqr_node with realtime_priority 0, twin-off '
                             'sim_node alone (default on: config/balbot.yaml\'s SCHED_FIFO priorities)')
    parser.add_argument('--floor-wakeup-limit', action='store_true',
                        help='hold a CPU wake-up limit of 0 during the relays\' rounds, as the loop nodes do when '
                             'the robot file gives them max_wakeup_latency 0 (not with --realtime off)')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['PYTHONPATH'] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get('PYTHONPATH')]))

    # The floor wakes as fast as the loop does: a limit held by loop nodes holds for every process.
    floor_wakeup_limit = args.floor_wakeup_limit and args.realtime != 'off' and can_hold_wakeup_limit()

    import rclpy

    rclpy.init()
    results = {}
    load_before = os.getloadavg()[0]
    stalls_before = sleep_overshoot(STALL_PROBE)
    try:
        for rate in args.rates:
            rounds = {graph: [] for graph in args.graphs}
            for index in range(args.rounds):  # alternate, so a disturbance hits all graphs alike
                for graph in args.graphs:
                    print(f'[bench_loop] {graph} at {rate:g} Hz for {args.duration:g} s, round {index + 1} '
                          f'(load {os.getloadavg()[0]:.2f})', flush=True)
                    rounds[graph].append(run_graph(graph, rate, args.duration, args.held, args.realtime,
                                                   floor_wakeup_limit))
                    if args.dump is not None:
                        args.dump.mkdir(parents=True, exist_ok=True)
                        np.savez(args.dump / f'{graph}_{rate:g}_{index}.npz',
                                 first=np.array(rounds[graph][-1]['first'], dtype=np.int64),
                                 last=np.array(rounds[graph][-1]['last'], dtype=np.int64))
            row = {graph: summarize(rounds[graph], rate, args.duration) for graph in args.graphs}
            add_ratios(row)
            results[f'{rate:g}'] = row
    except (NotReadyError, GraphError) as error:  # NotReadyError names the missing link
        raise SystemExit(f'[bench_loop] {error}') from None
    finally:
        rclpy.try_shutdown()
    stalls = {'before': stalls_before, 'after': sleep_overshoot(STALL_PROBE)}
    document = {'machine': machine_description(), 'machine_stalls': stalls,
                'load_average_1min': {'before': load_before, 'after': os.getloadavg()[0]},
                'duration_s': args.duration, 'rounds': args.rounds,
                'twin': 'held' if args.held else 'released, balancing',
                'realtime': args.realtime,
                'floor_wakeup_limit': floor_wakeup_limit,
                'headline': {'definition': 'p99 sensor-to-torque of the graph / p99 sensor-to-torque of '
                                           'relays_events in the same run, and the graph\'s lost samples '
                                           '(issue 14); results also give both ratios for the round trip and '
                                           'over the default-executor relays',
                             'by_rate': headline(results)},
                'results': results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=2) + '\n')
    print_table(results)
    print(f'[bench_loop] wrote {args.out}')
    return document


if __name__ == '__main__':
    main()
