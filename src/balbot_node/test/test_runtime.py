"""balbot_node.runtime.run_node, in a child process (it initialises rclpy and exits)."""

import json
import subprocess
import sys

CHILD = """
import gc, json, types
import balbot_model.shutdown as shutdown
from balbot_node.runtime import run_node

seen = {}


def spin(executor, node, context_ok):
    seen['frozen_when_spinning'] = gc.get_freeze_count()
    seen['walked_when_spinning'] = len(gc.get_objects())


class Node:  # what run_node asks of a node besides the spin: balbot_node.sim_time's guard, the teardown
    def add_on_set_parameters_callback(self, callback):
        seen['guarded'] = True

    def get_parameter(self, name):
        return types.SimpleNamespace(value=False)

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
    assert seen['frozen_when_spinning'] > 20_000, 'rclpy and the node were not frozen before the spin'
    assert seen['walked_when_spinning'] < seen['frozen_when_spinning'] / 100
