"""CPU a subscriber spends per received message, by how it takes the message (issue 14).

    ./balbot run python bench/bench_delivery.py [--duration 8] [--out bench/results/delivery.json]

A publisher process sends one message type at 1 kHz (the loop's top rate),
with the field sizes the loop's topics have; a subscriber process on
rclpy's EventsExecutor (as every balbot node) takes them, one variant at a
time, and reports its user + system CPU over ``--duration`` s divided by the
messages it received:

* **raw**: ``raw=True``, the bytes only: what DDS and the executor cost,
  the floor every other variant is given as a ratio to, measured in the
  same run;
* **typed**: rclpy's default, the bytes converted into the Python message;
* **raw + rosbags**: ``raw=True`` and the bytes decoded by rosbags
  (:mod:`balbot_node.cdr_input`), what kalman_node does with ``imu/data_raw``.

For ``sensor_msgs/Imu`` and ``sensor_msgs/JointState``. It decides which
inputs take the rosbags path: only where ``raw + rosbags`` is clearly below
``typed``.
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

PUBLISHER = r'''
import sys
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState
from balbot_model.shutdown import spin_until_stopped, stop_on_signals

rclpy.init(); stop_on_signals()
node = rclpy.create_node('delivery_publisher')
kind, rate = sys.argv[1], float(sys.argv[2])
if kind == 'Imu':
    message = Imu(); message.header.frame_id = 'imu_link'; message.linear_acceleration.z = 9.81
else:
    message = JointState(name=['left_wheel_joint', 'right_wheel_joint'], position=[0.1, 0.1], velocity=[0.2, 0.2])
publisher = node.create_publisher(type(message), 'bench/delivery', qos_profile_sensor_data)
node.create_timer(1.0 / rate, lambda: publisher.publish(message))
spin_until_stopped(EventsExecutor(), node, rclpy.ok)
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
    publisher = subprocess.Popen([sys.executable, '-c', PUBLISHER, kind, str(RATE)])
    try:  # the subscriber waits for the publisher's messages, not for a fixed time
        done = subprocess.run([sys.executable, '-c', SUBSCRIBER, kind, variant, str(duration)],
                              capture_output=True, text=True, timeout=duration + 60.0)
    finally:
        publisher.terminate()
        publisher.wait(10)
    if done.returncode != 0:
        raise SystemExit(f'{kind} {variant}: {done.stderr.strip()}')
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return {'messages': result['messages'], 'cpu_us_per_message': round(1e6 * result['cpu_s'] / result['messages'], 1)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=8.0, help='seconds measured per variant')
    parser.add_argument('--rounds', type=int, default=3, help='rounds, the variants alternating; medians kept')
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'delivery.json')
    args = parser.parse_args()
    rounds = {kind: {variant: [] for variant in VARIANTS} for kind in TYPES}
    for index in range(args.rounds):
        for kind in TYPES:
            for variant in VARIANTS:
                rounds[kind][variant].append(measure(kind, variant, args.duration))
                print(f'[bench_delivery] round {index + 1} {kind} {variant}: '
                      f'{rounds[kind][variant][-1]["cpu_us_per_message"]} µs', flush=True)
    results = {}
    for kind, variants in rounds.items():
        cost = {variant: round(statistics.median(r['cpu_us_per_message'] for r in runs), 1)
                for variant, runs in variants.items()}
        results[kind] = {'cpu_us_per_message': cost,
                         'ratio_to_raw': {variant: round(value / cost['raw'], 2) for variant, value in cost.items()},
                         'rounds': variants}
    report = {'machine': machine_description(), 'rate_hz': RATE, 'duration_s': args.duration,
              'rounds': args.rounds, 'executor': 'EventsExecutor', 'results': results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + '\n')
    print('subscriber CPU µs per message (ratio to raw, same run)')
    print(f'{"type":>10} ' + ' '.join(f'{variant:>20}' for variant in VARIANTS))
    for kind, result in results.items():
        cost, ratio = result['cpu_us_per_message'], result['ratio_to_raw']
        print(f'{kind:>10} ' + ' '.join(f'{cost[v]:>12.1f} ({ratio[v]:.2f})' for v in VARIANTS))
    print(f'[bench_delivery] wrote {args.out}')


if __name__ == '__main__':
    main()
