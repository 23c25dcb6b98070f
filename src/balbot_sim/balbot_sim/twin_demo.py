"""twin_demo: the main job. The twin balances, is pushed once, and is recorded.

Starts sim_node, kalman_node, lqr_node and the recorder as separate
processes (the robot's real node graph, with the drivers swapped for the
twin), holds the twin still until the estimator has calibrated the gyro,
lets go, pushes it once, stops everything, and prints a one-screen summary
from the recorded rosbag2 (MCAP) through ``balbot_analysis``'s analysis.

    python -m balbot_sim.twin_demo [--duration 12] [--tilt-deg 3] [--push-force 0.15] [--output DIR]
"""

import argparse
import math
import os
import sys
import time
from pathlib import Path

STARTUP_TIMEOUT = 30.0  # s for discovery and gyro calibration


def parse_arguments(argv):
    parser = argparse.ArgumentParser(prog='twin_demo', description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=12.0, help='seconds after release (default %(default)s)')
    parser.add_argument('--tilt-deg', type=float, default=5.0, help='initial tilt [deg] (default %(default)s)')
    parser.add_argument('--push-force', type=float, default=0.15, help='push [N] (default %(default)s)')
    parser.add_argument('--push-duration', type=float, default=0.1, help='push length [s] (default %(default)s)')
    parser.add_argument('--push-at', type=float, default=4.0, help='seconds after release (default %(default)s)')
    parser.add_argument('--output', type=Path, help='bag directory (default out/twin_<time>)')
    parser.add_argument('--params-file', type=Path, help='robot YAML (default config/balbot.yaml)')
    return parser.parse_args(argv)


class Operator:
    """The person at the robot: waits until the whole chain runs, lets go, pushes.

    Discovery between processes takes seconds on a loaded machine, so "the
    chain runs" means: the estimator publishes ``state``, the controller
    answers it on ``wheel_torque``, and the twin reports fresh commands.
    """

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState

        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node('twin_demo_operator')
        self.states = 0
        self.torques = 0
        self.twin_commanded = False
        self.node.create_subscription(JointState, 'state', self.on_state, qos_profile_sensor_data)
        self.node.create_subscription(JointState, 'wheel_torque', self.on_torque, qos_profile_sensor_data)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self.on_diagnostics, 10)

    def on_state(self, message):
        self.states += 1

    def on_torque(self, message):
        self.torques += 1

    def on_diagnostics(self, message):
        for status in message.status:
            if status.hardware_id == 'balbot_sim':
                self.twin_commanded = any(v.key == 'command' and v.value == 'fresh' for v in status.values)

    def chain_running(self):
        return self.states >= 50 and self.torques >= 50 and self.twin_commanded

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.rclpy.spin_once(self.node, timeout_sec=0.02)

    def wait_for_estimator(self, processes):
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while not self.chain_running():
            if time.monotonic() > deadline or not all(p.alive() for p in processes):
                raise RuntimeError('the estimator, controller and twin did not connect; see the node logs: '
                                   + ', '.join(str(p.log_path) for p in processes))
            self.spin_for(0.1)

    def trigger(self, service):
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError(f'service {service} is not available')
        future = client.call_async(Trigger.Request())
        self.rclpy.spin_until_future_complete(self.node, future, timeout_sec=10.0)
        return future.result()

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def run_twin(arguments):
    """Run the graph; returns the bag path."""
    from balbot_sim.processes import ROBOT_PARAMS, NodeProcess

    params_file = arguments.params_file or ROBOT_PARAMS
    bag = arguments.output or Path('out') / time.strftime('twin_%Y%m%d_%H%M%S')
    bag.parent.mkdir(parents=True, exist_ok=True)
    common = {'params_file': params_file}
    recorder = NodeProcess('balbot_analysis.recorder_node', params={'output': str(bag)}, **common)
    estimator = NodeProcess('balbot_estimator.kalman_node', **common)
    controller = NodeProcess('balbot_controller.lqr_node', params={'autostart': True}, **common)
    twin = NodeProcess('balbot_sim.sim_node', params={
        'hold_time': -1.0,
        'initial_state': [0.0, math.radians(arguments.tilt_deg), 0.0, 0.0],
        'push_force': arguments.push_force,
        'push_duration': arguments.push_duration,
    }, **common)
    nodes = [twin, estimator, controller]
    operator = Operator()
    try:
        print(f'[twin] holding the robot at {arguments.tilt_deg} deg while the gyro calibrates', flush=True)
        operator.wait_for_estimator(nodes + [recorder])
        operator.trigger('sim/release')
        print('[twin] released', flush=True)
        operator.spin_for(arguments.push_at)
        print(f'[twin] push: {operator.trigger("sim/push").message}', flush=True)
        operator.spin_for(max(0.0, arguments.duration - arguments.push_at))
    finally:
        operator.close()
        for process in nodes:
            process.stop()
        recorder.stop()
    return bag


def main(argv=None):
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        bag = run_twin(arguments)
    except (RuntimeError, KeyboardInterrupt) as error:
        sys.exit(f'twin_demo: {error}')
    from balbot_analysis import analyze

    summary, text, output = analyze.run(analyze.parse_arguments([str(bag)]))
    print(text)
    print(f'bag: {bag}\nplots and summary: {output}')
    return summary


if __name__ == '__main__':
    main()
