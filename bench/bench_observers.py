"""Does the loop hold while people work beside it? Observers join and leave a balancing twin (issue 30).

    ./balbot run python bench/bench_observers.py [--joins 100] [--push-every 2] [--push-force 0.3]
                                                 [--observer-transport default|shm|udp]
                                                 [--out bench/results/observers.json]

Starts the twin's loop (sim_node, kalman_node, lqr_node armed, the robot
file), lets it go, and while it balances with a push of ``--push-force``
every ``--push-every`` s (alternating in sign), runs ``--joins`` observer
processes one after another, cycling through what people run by hand:

- ``./balbot op status`` (it subscribes to ``state``, ``wheel_torque`` and
  ``diagnostics`` for its readiness line);
- a topic echo of ``state`` (what ``ros2 topic echo state`` does: a new
  participant with one reader, printing ten messages, then gone);
- the recorder, for one second.

``--observer-transport`` chooses the observers' Fast DDS transports:
``shm`` is rmw_fastrtps's own under LOCALHOST (shared memory and loopback
UDP, op included), ``udp`` loopback UDP alone for all of them
(``config/fastdds_observer.xml``, as docs/reliability.md "Observers beside
the loop" says to start them), ``default`` leaves each tool to its own (op
chooses UDP, the echo and the recorder shared memory).

It reports lqr_node's own count of torque publishes that took longer than
a period and the longest of them (``publish_stalls``, ``longest_publish``),
the longest interval between consecutive ``state`` and ``wheel_torque``
writes (DDS source timestamps, from a probe created before the nodes: read
"at most", the probe may be the one that stalled), the samples sim_node
missed, and falls (|θ| of the ground truth beyond 45°; the twin is reset,
re-armed and let go again after one).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_join import longest_intervals, record_write_times
from bench_loop import start_twin, stop_graph
from machine import machine_description

from balbot_model import interface

OBSERVERS = ('op_status', 'echo_state', 'recorder')
TRANSPORTS = ('shm', 'udp')
EMPTY_PROFILES = '<?xml version="1.0"?><profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"/>'
FALLEN = math.radians(45.0)
STARTUP = 60.0  # s for discovery and the estimator's calibration


def echo(topic, count):
    """``ros2 topic echo TOPIC`` for ``count`` messages: the observer this bench starts as a process."""
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from balbot_node.client import GraphClient, wait_until

    client = GraphClient('echo')
    received = []
    client.node.create_subscription(JointState, topic, received.append, qos_profile_sensor_data)
    try:
        wait_until(lambda: len(received) >= count, 20.0, f'{count} messages on {topic}')
        for message in received[:count]:
            print(list(message.position), list(message.velocity))
    finally:
        client.close()


def observer_command(kind, scratch, index):
    python = sys.executable
    if kind == 'op_status':
        return [python, '-m', 'balbot_node.operator', 'status']
    if kind == 'echo_state':
        return [python, str(Path(__file__).resolve()), '--echo', interface.TOPIC_STATE, '10']
    bag = Path(scratch) / f'bag{index}'
    return [python, '-m', 'balbot_analysis.recorder_node', '--ros-args', '-p', f'output:={bag}']


def run_observer(kind, scratch, index, environment):
    """Start one observer, let it do its job (the recorder: one second), and wait for its end; its exit status."""
    command = observer_command(kind, scratch, index)
    log = (Path(scratch) / f'observer{index}.log').open('w')
    process = subprocess.Popen(command, env=environment, stdout=log, stderr=subprocess.STDOUT)
    if kind == 'recorder':  # its job is to run: one second once it records the loop's topics
        log_path = Path(scratch) / f'observer{index}.log'
        deadline = time.monotonic() + 20.0
        while 'recording /wheel_torque' not in log_path.read_text() and process.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        process.terminate()
    try:
        return process.wait(timeout=30.0)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait()


def longest_interval_ms(stamps_ns):
    """The longest interval between consecutive write times [ms], 0 for fewer than two."""
    longest = longest_intervals(stamps_ns, count=1)
    return longest[0][0] if longest else 0.0


def run(arguments):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from balbot_node.client import GraphClient, wait_until
    from balbot_node.readiness import ReadinessMonitor
    from balbot_node.share import bringup_file

    client = GraphClient('bench_observers')
    writes = record_write_times(client)
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    pitch, estimate = [0.0], [0.0]  # the twin's and the estimator's newest θ [rad]
    client.node.create_subscription(JointState, interface.TOPIC_SIM_STATE,
                                    lambda message: pitch.__setitem__(0, message.position[1]), deep)
    client.node.create_subscription(JointState, interface.TOPIC_STATE,
                                    lambda message: estimate.__setitem__(0, message.position[1]), deep)
    diagnostics = {}

    def on_diagnostics(message):
        for status in message.status:
            diagnostics[status.hardware_id] = {v.key: v.value for v in status.values}

    client.node.create_subscription(DiagnosticArray, interface.TOPIC_DIAGNOSTICS, on_diagnostics, 50)

    def let_go():
        monitor = ReadinessMonitor(client)
        monitor.wait(STARTUP, list(processes.values()))
        monitor.wait_live()
        monitor.close()
        client.trigger(interface.SERVICE_SIM_RELEASE)

    scratch = tempfile.TemporaryDirectory(prefix='bench_observers_')
    environment = dict(os.environ)
    if arguments.observer_transport == 'udp':
        environment.update(ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
                           FASTRTPS_DEFAULT_PROFILES_FILE=str(bringup_file('config', 'fastdds_observer.xml')))
    elif arguments.observer_transport == 'shm':  # a profile of the caller's own: op leaves the transports alone
        empty = Path(scratch.name) / 'empty_profiles.xml'
        empty.write_text(EMPTY_PROFILES)
        environment.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', FASTRTPS_DEFAULT_PROFILES_FILE=str(empty))
    processes = start_twin(200)
    falls, pushes, exits, before = 0, 0, [], {}
    try:
        let_go()
        for writes_of_topic in writes.values():
            writes_of_topic.clear()  # from the release on
        wait_until(lambda: {interface.HARDWARE_CONTROLLER, interface.HARDWARE_SIM} <= diagnostics.keys(), 5.0,
                   'diagnostics of lqr_node and sim_node')
        before = {hardware: dict(values) for hardware, values in diagnostics.items()}
        next_push = time.monotonic() + arguments.push_every
        for index in range(arguments.joins):
            if time.monotonic() >= next_push:
                force = arguments.push_force * (1 if pushes % 2 == 0 else -1)
                client.set_parameters('sim_node', {'push_force': force})
                client.trigger(interface.SERVICE_SIM_PUSH)
                pushes += 1
                next_push = time.monotonic() + arguments.push_every
            kind = OBSERVERS[index % len(OBSERVERS)]
            code = run_observer(kind, scratch.name, index, environment)
            exits.append((kind, code))
            if code != 0:
                said = (Path(scratch.name) / f'observer{index}.log').read_text().strip().splitlines()
                print(f'{kind} exited {code}: {said[-1] if said else ""}', flush=True)
            if abs(pitch[0]) > FALLEN:
                falls += 1
                print(f'fell after join {index + 1}', flush=True)
                client.trigger(interface.SERVICE_SIM_RESET)
                # lqr_node refuses to arm while its last state is fallen: wait for the estimator to re-sync.
                wait_until(lambda: abs(pitch[0]) < 0.2 and abs(estimate[0]) < 0.2, 20.0,
                           'the reset twin, and its estimate, upright')
                wait_until(lambda: client.set_bool(interface.SERVICE_ENABLE, True).success, 10.0, 'lqr_node armed')
                let_go()
            if (index + 1) % 10 == 0:
                print(f'{index + 1} joins, {falls} falls', flush=True)
        wait_until(lambda: interface.HARDWARE_CONTROLLER in diagnostics, 5.0, 'lqr_node diagnostics')
        time.sleep(1.5)  # one more diagnostics round, so the counts include the last join
    finally:
        client.close()
        stop_graph(processes)
        scratch.cleanup()
    controller, twin = diagnostics.get(interface.HARDWARE_CONTROLLER, {}), diagnostics.get(interface.HARDWARE_SIM, {})

    def since_release(values, hardware, key):
        return int(values.get(key, 0)) - int(before[hardware].get(key, 0))

    return {
        'joins': arguments.joins, 'pushes': pushes, 'push_force_n': arguments.push_force,
        'observer_transport': arguments.observer_transport,
        'observers_failed': {kind: sum(code != 0 for k, code in exits if k == kind) for kind in OBSERVERS},
        'falls': falls,
        'publish_stalls': since_release(controller, interface.HARDWARE_CONTROLLER, interface.KEY_PUBLISH_STALLS),
        'longest_publish_ms_since_start': round(float(controller.get(interface.KEY_LONGEST_PUBLISH, 'nan')) * 1e3, 1),
        'state_gaps': since_release(controller, interface.HARDWARE_CONTROLLER, 'state_gaps'),
        'samples_missed_by_sim_node': since_release(twin, interface.HARDWARE_SIM, 'samples_missed'),
        'longest_state_interval_ms': longest_interval_ms(writes[interface.TOPIC_STATE]),
        'longest_wheel_torque_interval_ms': longest_interval_ms(writes[interface.TOPIC_WHEEL_TORQUE]),
    }


def parse_arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--joins', type=int, default=100)
    parser.add_argument('--push-every', type=float, default=2.0, help='s between pushes')
    parser.add_argument('--push-force', type=float, default=0.3, help='N')
    parser.add_argument('--observer-transport', choices=('default', *TRANSPORTS), default='default')
    parser.add_argument('--out', type=Path, default=None, help='JSON results')
    parser.add_argument('--echo', nargs=2, metavar=('TOPIC', 'COUNT'), help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def main(argv=None):
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    if arguments.echo:
        echo(arguments.echo[0], int(arguments.echo[1]))
        return
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    started = time.time()
    result = {'machine': machine_description(), 'started': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime(started)),
              **run(arguments)}
    result['seconds'] = round(time.time() - started)
    print(json.dumps(result, indent=1))
    if arguments.out:
        arguments.out.write_text(json.dumps(result, indent=1) + '\n')


if __name__ == '__main__':
    main()
