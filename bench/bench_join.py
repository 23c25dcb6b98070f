"""Do the loop's writers stop while a reader joins their topics? (the readiness contract's link 5)

    ./balbot run python bench/bench_join.py [--graph main_job|balbot] [--rate 1000] [--starts 6]
                                            [--seconds 8] [--out bench/results/join.json]

Starts the graph ``--starts`` times (the twin held, as at start-up: nothing
is released) and, from a probe created before the nodes, records the DDS
write time (``source_timestamp``) of every ``state`` (kalman_node) and
``wheel_torque`` (lqr_node) for ``--seconds`` after the first torque. Per
start it reports the two longest intervals between consecutive writes of
each topic, and where they began (ms after the first write). The loop
writes every sample (1 ms at 1 kHz), so an interval of hundreds of ms is a
writer that stopped. *main_job* has the recorder, which subscribes to the
topics it finds once a second while the loop runs; *balbot* has no reader
joining after the probe.

The probe runs at normal priority and may miss messages when the loop takes
the cores, which also shows as an interval: read a gap as "at most".
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from bench_loop import start_main_job, start_twin, stop_graph
from machine import machine_description

from balbot_model import interface

GRAPHS = {'main_job': start_main_job, 'balbot': start_twin}
FIRST_TORQUE_TIMEOUT = 60.0  # s for discovery and the estimator's calibration


def longest_intervals(stamps_ns, count=2):
    """The ``count`` longest intervals between consecutive stamps: [(interval ms, start ms after the first)]."""
    stamps = sorted(stamps_ns)
    intervals = sorted(((b - a, a) for a, b in zip(stamps, stamps[1:], strict=False)), reverse=True)[:count]
    return [(round(gap / 1e6, 1), round((start - stamps[0]) / 1e6)) for gap, start in intervals]


def record_write_times(client):
    """{topic: [DDS write time, ns]} of every ``state`` and ``wheel_torque``, filled as ``client`` receives them."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    writes = {interface.TOPIC_STATE: [], interface.TOPIC_WHEEL_TORQUE: []}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    for topic, stamps in writes.items():
        client.node.create_subscription(JointState, topic, lambda _, info, s=stamps: s.append(info['source_timestamp']),
                                        qos, raw=True)
    return writes


def one_start(graph, rate, seconds):
    from balbot_node.client import GraphClient, wait_until

    client = GraphClient('bench_join')
    writes = record_write_times(client)
    scratch = tempfile.TemporaryDirectory(prefix='bench_join_')
    processes = GRAPHS[graph](rate, scratch=scratch.name)
    try:
        wait_until(lambda: writes[interface.TOPIC_WHEEL_TORQUE], FIRST_TORQUE_TIMEOUT, 'no wheel_torque')
        time.sleep(seconds)  # a fixed window: what is measured is what happens in it
    finally:
        stop_graph(processes)
        client.close()
        scratch.cleanup()
    return {topic: {'messages': len(stamps), 'longest_intervals_ms': longest_intervals(stamps)}
            for topic, stamps in writes.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--graph', choices=list(GRAPHS), default='main_job')
    parser.add_argument('--rate', type=float, default=1000.0, help='sensor rate [Hz]')
    parser.add_argument('--starts', type=int, default=6)
    parser.add_argument('--seconds', type=float, default=8.0, help='window after the first torque [s]')
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'join.json')
    args = parser.parse_args(argv)
    starts = []
    for index in range(args.starts):
        starts.append(one_start(args.graph, args.rate, args.seconds))
        print(f'[bench_join] {args.graph} at {args.rate:g} Hz, start {index + 1}: '
              + '; '.join(f'{topic} {entry["longest_intervals_ms"]}' for topic, entry in starts[-1].items()),
              flush=True)
    result = {'machine': machine_description(), 'graph': args.graph, 'rate_hz': args.rate,
              'seconds': args.seconds, 'starts': starts}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + '\n')
    print(f'[bench_join] wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
