"""balbot_node.runtime.run_node, in a child process (it initialises rclpy and exits)."""

import json
import subprocess
import sys

CHILD = """
import gc, json
import balbot_model.shutdown as shutdown
from balbot_node.runtime import run_node

seen = {}


def spin(executor, node, context_ok, new_future):
    seen['spins_periods_with'] = f'{new_future.__module__}.{new_future.__name__}'
    seen['frozen_when_spinning'] = gc.get_freeze_count()
    seen['walked_when_spinning'] = len(gc.get_objects())


class Node:
    def destroy_node(self):
        seen['destroyed'] = True


shutdown.spin_until_stopped = spin  # run_node imports it when called
try:
    run_node('test_node', Node, [])
except SystemExit as done:
    seen['status'] = done.code
print(json.dumps(seen))
"""


def test_a_node_spins_with_its_start_up_objects_frozen_out_of_the_collector():
    output = subprocess.run([sys.executable, '-c', CHILD], capture_output=True, text=True, timeout=60,
                            check=True).stdout
    seen = json.loads(output.strip().splitlines()[-1])
    assert seen['status'] == 0 and seen.get('destroyed')
    assert seen['spins_periods_with'] == 'rclpy.task.Future'
    assert seen['frozen_when_spinning'] > 20_000, 'rclpy and the node were not frozen before the spin'
    assert seen['walked_when_spinning'] < seen['frozen_when_spinning'] / 100


SPIN_CHILD = """
import json
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.task import Future
from balbot_model import shutdown

rclpy.init()
node = rclpy.create_node('spin_period_test')
ticks = []
node.create_timer(0.001, lambda: ticks.append(1))
periods = iter([True, True, False])
shutdown.stop_on_signals()
shutdown.spin_until_stopped(EventsExecutor(), node, lambda: next(periods), Future)
print(json.dumps({'ticks': len(ticks)}))
"""


def test_the_events_executor_runs_a_period_of_callbacks_per_return_to_python():
    # Two periods of SPIN_TIMEOUT with a 1 kHz timer: ~200 callbacks. spin_once would run two.
    output = subprocess.run([sys.executable, '-c', SPIN_CHILD], capture_output=True, text=True, timeout=60,
                            check=True).stdout
    ticks = json.loads(output.strip().splitlines()[-1])['ticks']
    assert ticks > 50, f'{ticks} timer callbacks in two spin periods'
