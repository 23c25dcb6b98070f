"""CPU per message on each side of one DDS delivery, by how the message is taken and sent (issue 14).

    ./balbot run python bench/bench_delivery.py [--duration 8] [--out bench/results/delivery.json]

A publisher process sends one message type at 1 kHz (the loop's top rate),
with the field sizes the loop's topics have, to a subscriber process on
rclpy's EventsExecutor (as every balbot node). One variant at a time, the
measured process reports its user + system CPU over ``--duration`` s
divided by the messages.

The **subscriber**, by how it takes the message:

* **raw**: ``raw=True``, the bytes only: what DDS and the executor cost,
  the floor every other variant is given as a ratio to, measured in the
  same run;
* **typed**: rclpy's default, the bytes converted into the Python message;
* **raw + rosbags**: ``raw=True`` and the bytes decoded by rosbags
  (:mod:`balbot_node.cdr_input`), what kalman_node does with ``imu/data_raw``.

The **publisher**, by how it sends the message (to a raw subscriber), the
numbers changing per message as in the loop's nodes:

* **bytes**: the same serialized bytes every time: what DDS and the timer
  cost, the floor;
* **typed**: the rclpy message, its stamp and values set, then
  ``publish``: rclpy converts it from Python;
* **template**: :class:`balbot_node.cdr_output.CdrTemplate` writes the
  stamp and values into its bytes, which are published, as sim_node,
  kalman_node and lqr_node do.

For ``sensor_msgs/Imu`` and ``sensor_msgs/JointState``. It decides which
inputs take the rosbags path (only where ``raw + rosbags`` is clearly below
``typed``) and whether the nodes publish templates.
"""

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from machine import machine_description

RATE = 1000.0  # Hz
TYPES = {
    'Imu': 'sensor_msgs.msg.Imu',
    'JointState': 'sensor_msgs.msg.JointState',
}
VARIANTS = ('raw', 'typed', 'raw_rosbags')
PUBLISHER_VARIANTS = ('bytes', 'typed', 'template')

PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState
from balbot_model.shutdown import spin_until_stopped, stop_on_signals
from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate, wire_bytes

rclpy.init(); stop_on_signals()
node = rclpy.create_node('delivery_publisher')
kind, rate, variant, duration = sys.argv[1], float(sys.argv[2]), sys.argv[3], float(sys.argv[4])
if kind == 'Imu':  # sim_node's imu/data_raw: stamp, rates and accelerations change
    message = Imu(); message.header.frame_id = 'imu_link'; message.linear_acceleration.z = 9.81
    fields = [*STAMP_FIELDS, 'angular_velocity.x', 'angular_velocity.y', 'angular_velocity.z',
              'linear_acceleration.x', 'linear_acceleration.y', 'linear_acceleration.z']
else:  # kalman_node's state: stamp, positions and velocities change
    message = JointState(name=['wheel', 'pitch'], position=[0.1, 0.1], velocity=[0.2, 0.2])
    fields = [*STAMP_FIELDS, 'position', 'velocity']
publisher = node.create_publisher(type(message), 'bench/delivery', qos_profile_sensor_data)
template, data, sent = CdrTemplate(message, fields), wire_bytes(message), [0]


def send():
    sent[0] += 1
    value = sent[0] * 1e-6
    if variant == 'bytes':
        publisher.publish(data)
    elif variant == 'template' and kind == 'Imu':
        publisher.publish(template.pack(sent[0], 7, value, 0.2, 0.3, 0.4, 0.5, 9.81))
    elif variant == 'template':
        publisher.publish(template.pack(sent[0], 7, (value, 0.1), (0.2, 0.2)))
    elif variant == 'typed' and kind == 'Imu':
        message.header.stamp.sec, message.header.stamp.nanosec = sent[0], 7
        message.angular_velocity.x, message.angular_velocity.y, message.angular_velocity.z = value, 0.2, 0.3
        message.linear_acceleration.x, message.linear_acceleration.y, message.linear_acceleration.z = 0.4, 0.5, 9.81
        publisher.publish(message)
    elif variant == 'typed':
        message.header.stamp.sec, message.header.stamp.nanosec = sent[0], 7
        message.position, message.velocity = [value, 0.1], [0.2, 0.2]
        publisher.publish(message)
    else:  # for the subscriber's runs: the same message every time
        publisher.publish(message)


node.create_timer(1.0 / rate, send)
executor = EventsExecutor()
if duration <= 0.0:
    spin_until_stopped(executor, node, rclpy.ok)
    sys.exit()
executor.add_node(node)
deadline = time.monotonic() + 30.0
while publisher.get_subscription_count() == 0 or sent[0] < 1000:  # discovery, then a second of warm-up
    executor.spin_once(timeout_sec=0.1)
    if time.monotonic() > deadline:
        sys.exit('no subscriber within 30 s')
cpu, count, end = time.process_time(), sent[0], time.monotonic() + duration
while time.monotonic() < end:
    executor.spin_once(timeout_sec=0.1)
print(json.dumps({'messages': sent[0] - count, 'cpu_s': time.process_time() - cpu}))
'''

SUBSCRIBER = r'''
import json, sys, time
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState
from balbot_node.cdr_input import decoder

kind, variant, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
message_type = {'Imu': Imu, 'JointState': JointState}[kind]
rclpy.init()
node = rclpy.create_node('delivery_subscriber')
received = [0]
if variant == 'raw_rosbags':
    decode = decoder(message_type)
    def on_message(data):
        decode(data)
        received[0] += 1
else:
    def on_message(message):
        received[0] += 1
node.create_subscription(message_type, 'bench/delivery', on_message, qos_profile_sensor_data,
                         raw=variant != 'typed')
executor = EventsExecutor()
executor.add_node(node)
deadline = time.monotonic() + 30.0
while received[0] < 1000:  # discovery, then a second of warm-up
    executor.spin_once(timeout_sec=0.1)
    if time.monotonic() > deadline:
        sys.exit('no messages from the publisher within 30 s')
cpu, count, end = time.process_time(), received[0], time.monotonic() + duration
while time.monotonic() < end:
    executor.spin_once(timeout_sec=0.1)
print(json.dumps({'messages': received[0] - count, 'cpu_s': time.process_time() - cpu}))
'''


def measure(kind, variant, duration):
    """Subscriber CPU µs per message for one type and variant, against a fresh publisher."""
    publisher = subprocess.Popen([sys.executable, '-c', PUBLISHER, kind, str(RATE), 'plain', '0'])
    try:  # the subscriber waits for the publisher's messages, not for a fixed time
        done = subprocess.run([sys.executable, '-c', SUBSCRIBER, kind, variant, str(duration)],
                              capture_output=True, text=True, timeout=duration + 60.0)
    finally:
        publisher.terminate()
        publisher.wait(10)
    return _result(f'{kind} {variant}', done)


def measure_publisher(kind, variant, duration):
    """Publisher CPU µs per message for one type and variant, to a fresh raw subscriber."""
    subscriber = subprocess.Popen([sys.executable, '-c', SUBSCRIBER, kind, 'raw', str(duration + 60.0)],
                                  stdout=subprocess.DEVNULL)
    try:  # the publisher waits for the subscriber, not for a fixed time
        done = subprocess.run([sys.executable, '-c', PUBLISHER, kind, str(RATE), variant, str(duration)],
                              capture_output=True, text=True, timeout=duration + 60.0)
    finally:
        subscriber.terminate()
        subscriber.wait(10)
    return _result(f'{kind} publisher {variant}', done)


def _result(what, done):
    if done.returncode != 0:
        raise SystemExit(f'{what}: {done.stderr.strip()}')
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return {'messages': result['messages'], 'cpu_us_per_message': round(1e6 * result['cpu_s'] / result['messages'], 1)}


def summarize(rounds, floor):
    """Medians per type and variant, and their ratios to ``floor``'s."""
    results = {}
    for kind, variants in rounds.items():
        cost = {variant: round(statistics.median(r['cpu_us_per_message'] for r in runs), 1)
                for variant, runs in variants.items()}
        ratios = {variant: round(value / cost[floor], 2) for variant, value in cost.items()}
        results[kind] = {'cpu_us_per_message': cost, 'ratio_to_' + floor: ratios, 'rounds': variants}
    return results


def print_table(title, results, variants, floor):
    print(f'{title} (ratio to {floor}, same run)')
    print(f'{"type":>10} ' + ' '.join(f'{variant:>20}' for variant in variants))
    for kind, result in results.items():
        cost, ratio = result['cpu_us_per_message'], result['ratio_to_' + floor]
        print(f'{kind:>10} ' + ' '.join(f'{cost[v]:>12.1f} ({ratio[v]:.2f})' for v in variants))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=8.0, help='seconds measured per variant')
    parser.add_argument('--rounds', type=int, default=3, help='rounds, the variants alternating; medians kept')
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'delivery.json')
    args = parser.parse_args()
    rounds = {kind: {variant: [] for variant in VARIANTS} for kind in TYPES}
    sending = {kind: {variant: [] for variant in PUBLISHER_VARIANTS} for kind in TYPES}
    for index in range(args.rounds):
        for kind in TYPES:
            for variant in VARIANTS:
                rounds[kind][variant].append(measure(kind, variant, args.duration))
                print(f'[bench_delivery] round {index + 1} {kind} {variant}: '
                      f'{rounds[kind][variant][-1]["cpu_us_per_message"]} µs', flush=True)
            for variant in PUBLISHER_VARIANTS:
                sending[kind][variant].append(measure_publisher(kind, variant, args.duration))
                print(f'[bench_delivery] round {index + 1} {kind} publisher {variant}: '
                      f'{sending[kind][variant][-1]["cpu_us_per_message"]} µs', flush=True)
    results, publisher = summarize(rounds, 'raw'), summarize(sending, 'bytes')
    report = {'machine': machine_description(), 'rate_hz': RATE, 'duration_s': args.duration,
              'rounds': args.rounds, 'executor': 'EventsExecutor', 'results': results, 'publisher': publisher}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + '\n')
    print_table('subscriber CPU µs per message', results, VARIANTS, 'raw')
    print_table('publisher CPU µs per message', publisher, PUBLISHER_VARIANTS, 'bytes')
    print(f'[bench_delivery] wrote {args.out}')


if __name__ == '__main__':
    main()
