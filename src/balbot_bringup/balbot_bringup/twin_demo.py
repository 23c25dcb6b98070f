"""twin_demo: the main job. The twin balances, is pushed once, and is recorded.

Starts sim_node, kalman_node, lqr_node and the recorder as separate
processes (the robot's real node graph, with the drivers swapped for the
twin) from ``twin.launch.yaml`` through the pip path's launch runner
(:mod:`balbot_bringup.launch_runner`): the graph that ``ros2 launch
balbot_bringup twin.launch.yaml record:=true`` starts, with this demo's
options as the file's arguments. The twin starts held; it is let go only
once the controller is in the loop by the readiness contract
(:mod:`balbot_node.readiness`: the estimator is past calibration, lqr_node
answers its states, and the twin applies those answers). Then it is pushed
once, everything is stopped, and a one-screen summary of the recorded
rosbag2 (MCAP) is printed through ``balbot_analysis``'s analysis.

With ``--emulated-robot`` the graph is the robot's own, ``robot.launch.yaml
emulate:=true``: the drivers (imu_node, encoder_node, qik_node) on an
emulated robot's devices (balbot_sim's emulator_node, its physics driven by
voltage through the Qik), kalman_node and lqr_node. lqr_node starts disarmed
there, as on the robot; the demo arms it as one arms the robot: held upright,
once the rest of the loop is ready (the readiness contract without its armed
link; the wheels link is qik_node's: it drove the zero answers to the Qik),
and lets go. ``--emulator-parameter-set`` makes the emulated robot another
robot than the one the nodes believe.

With ``--excitation`` the run is an identification experiment instead of
a push (docs/analysis.md, "Identify the robot"): ``--settle`` seconds after
the release, lqr_node's ``excite`` adds its PRBS torque for
``--excitation-duration`` seconds while the robot balances, and the demo
stops once that has ended; the bag then holds ``excitation`` (and, on the
emulated robot, ``motor_voltage``) for ``balbot_analysis.identify``.

The last line of the summary says whether the robot balanced; the demo
exits 1 when it fell or did not settle (``summary.json``'s ``outcome``).

    python -m balbot_bringup.twin_demo [--duration 12] [--tilt-deg 3] [--push-force 0.15] [--output DIR]
                                       [--controller lqr|mpc]
                                       [--emulated-robot [--emulator-parameter-set NAME|PATH]]
                                       [--excitation [--excitation-duration 30] [--settle 3]]
"""

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

STARTUP_TIMEOUT = 60.0  # s for discovery, gyro calibration and the first answered states
TWIN_LAUNCH = 'twin.launch.yaml'  # in balbot_bringup's share/launch
ROBOT_LAUNCH = 'robot.launch.yaml'  # with emulate:=true


def parse_arguments(argv):
    parser = argparse.ArgumentParser(prog='twin_demo', description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=12.0, help='seconds after release (default %(default)s)')
    parser.add_argument('--tilt-deg', type=float, default=5.0, help='initial tilt [deg] (default %(default)s)')
    parser.add_argument('--push-force', type=float, default=0.15, help='push [N] (default %(default)s)')
    parser.add_argument('--push-duration', type=float, default=0.1, help='push length [s] (default %(default)s)')
    parser.add_argument('--push-at', type=float, default=4.0, help='seconds after release (default %(default)s)')
    parser.add_argument('--output', type=Path, help='bag directory (default out/twin_<time>)')
    parser.add_argument('--params-file', type=Path, help='robot YAML (default config/balbot.yaml)')
    parser.add_argument('--emulated-robot', action='store_true',
                        help="the robot's graph (drivers, estimator, controller) on an emulated robot")
    parser.add_argument('--emulator-parameter-set', metavar='NAME|PATH',
                        help='with --emulated-robot: the parameter set the emulated robot is (default: the nodes\')')
    parser.add_argument('--controller', choices=('lqr', 'mpc'), default='lqr',
                        help='lqr_node, or mpc_node: it plans within the battery voltage (default %(default)s)')
    parser.add_argument('--excitation', action='store_true',
                        help="an identification experiment instead of the push: lqr_node's excite PRBS")
    parser.add_argument('--excitation-duration', type=float, default=30.0,
                        help='with --excitation: its length [s] (default %(default)s)')
    parser.add_argument('--settle', type=float, default=3.0,
                        help='with --excitation: seconds from the release to its start (default %(default)s)')
    arguments = parser.parse_args(argv)
    if arguments.emulator_parameter_set and not arguments.emulated_robot:
        parser.error('--emulator-parameter-set needs --emulated-robot')
    if not (1.0 <= arguments.excitation_duration <= 600.0):
        parser.error('--excitation-duration must be 1-600 s (lqr_node\'s excitation_duration range)')
    return arguments


def launch_arguments(arguments, bag, emulator_dir=None):
    """The launch file's arguments for these options: the file holds the graph, the demo only values."""
    from balbot_bringup.launch_file import yaml_text

    values = {
        'record': 'true',
        'output': yaml_text(str(bag)),  # quoted: a directory named like a number stays a string
        'initial_tilt': yaml_text(math.radians(arguments.tilt_deg)),
        'push_force': yaml_text(float(arguments.push_force)),
        'push_duration': yaml_text(float(arguments.push_duration)),
        'controller': arguments.controller,
    }
    if arguments.params_file:
        values['params_file'] = str(arguments.params_file)
    if arguments.emulated_robot:
        values.update(emulate='true', emulator_dir=str(emulator_dir))
        if arguments.emulator_parameter_set:
            values['emulator_parameter_set'] = yaml_text(str(arguments.emulator_parameter_set))
    return values


def run_twin(arguments):
    """Run the graph; returns the bag path."""
    from balbot_analysis.recording import BALBOT_TOPICS, twin_topics
    from balbot_bringup import launch_file
    from balbot_bringup.launch_runner import Launch
    from balbot_model import interface
    from balbot_node.client import GraphClient
    from balbot_node.readiness import LoopReadiness, ReadinessMonitor

    bag = arguments.output or Path('out') / time.strftime('twin_%Y%m%d_%H%M%S')
    bag.parent.mkdir(parents=True, exist_ok=True)
    emulator_dir = Path(tempfile.mkdtemp(prefix='balbot_emulator_')) if arguments.emulated_robot else None
    # The twin, or the emulated robot, starts held (the file says so), as a hand holds the robot.
    file = ROBOT_LAUNCH if arguments.emulated_robot else TWIN_LAUNCH
    launch = Launch(launch_file.load(launch_file.locate(file), launch_arguments(arguments, bag, emulator_dir)))
    client = GraphClient('twin_demo_operator')
    try:
        what = 'the emulated robot' if arguments.emulated_robot else 'the robot'
        print(f'[twin] holding {what} at {arguments.tilt_deg} deg until the controller is in the loop', flush=True)
        if launch.left_out:
            print(f'[twin] {", ".join(launch.left_out)}: not installed (no pip wheel), running without them',
                  flush=True)
        nodes = launch.start()
        # Released only once the recorder records every topic: balbot_node.readiness, link 5. On the robot's
        # graph lqr_node starts disarmed, and is armed below, as one arms the robot once the rest is ready.
        recorded = [client.resolve(topic) for topic in (BALBOT_TOPICS if arguments.emulated_robot else twin_topics())]
        readiness = LoopReadiness(wheels=interface.HARDWARE_DRIVE, recorded=recorded, armed=False) \
            if arguments.emulated_robot else LoopReadiness(recorded=recorded)
        monitor = ReadinessMonitor(client, readiness=readiness)
        monitor.wait(STARTUP_TIMEOUT, nodes)
        # The twin's lqr_node is armed already (autostart); enabling again restarts its latency figures (and,
        # on the robot's graph, qik_node's restart at the first torque after the disarmed zeros), so that the
        # summary describes the free run, not the start-up seconds while the robot was held.
        armed = client.set_bool(interface.SERVICE_ENABLE, True)
        if not armed.success:
            raise RuntimeError(f'{arguments.controller}_node refused to arm: {armed.message}')
        readiness.armed = True  # a disarmed controller is silent: its answers are proved now
        monitor.wait(STARTUP_TIMEOUT, nodes)
        monitor.wait_live()  # let go while the loop runs, not inside a stall of the host
        monitor.close()
        print(f'[twin] {client.trigger(interface.SERVICE_SIM_RELEASE).message}', flush=True)
        if arguments.excitation:
            excite(client, arguments)
        else:
            time.sleep(arguments.push_at)  # the twin runs on its own: nothing to wait for but the clock
            print(f'[twin] push: {client.trigger(interface.SERVICE_SIM_PUSH).message}', flush=True)
            time.sleep(max(0.0, arguments.duration - arguments.push_at))
    finally:
        client.close()
        launch.stop()  # the last started first: the recorder, started first, stops last
        if emulator_dir is not None:
            shutil.rmtree(emulator_dir, ignore_errors=True)
    return bag


def excite(client, arguments):
    """The identification experiment: settle, excite for its duration, and a second to end on."""
    from balbot_model import interface

    time.sleep(arguments.settle)
    controller = f'{arguments.controller}_node'
    for name, successful, reason in client.set_parameters(controller, {
            'excitation_duration': float(arguments.excitation_duration)}):
        if not successful:
            raise RuntimeError(f'{controller} refused {name}: {reason}')
    started = client.trigger(interface.SERVICE_EXCITE)
    if not started.success:
        raise RuntimeError(f'{controller} refused the excitation: {started.message}')
    print(f'[twin] {started.message}', flush=True)
    time.sleep(arguments.excitation_duration + 1.0)  # it ends by itself; the robot balances on meanwhile


def main(argv=None):
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        bag = run_twin(arguments)
    except (RuntimeError, TimeoutError, ValueError, KeyboardInterrupt) as error:  # ValueError: LaunchFileError
        sys.exit(f'twin_demo: {error}')
    from balbot_analysis import analyze

    summary, text, output = analyze.run(analyze.parse_arguments([str(bag)]))
    print(text)
    print(f'bag: {bag}\nplots and summary: {output}')
    verdict = summary['outcome']
    print(f'[twin] {verdict["reason"]}', flush=True)
    if verdict['result'] != 'balanced':
        sys.exit(1)
    return summary


if __name__ == '__main__':
    main()
