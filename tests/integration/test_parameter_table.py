"""The parameter tables of docs/parameters.md against the running nodes, and every parameter described and ranged.

One collection for the module (:func:`balbot_node.parameter_table.collect`: every node of NODES started
with the robot file and asked over their parameter services), shared by the tests; the command line
(``--check``/``--write``) is run as a user runs it.
"""

import math
import subprocess
import sys

import pytest

from balbot_node import parameter_table
from balbot_node.parameter_table import (
    NODES,
    check,
    missing_descriptions,
    missing_ranges,
    present_devices,
    render,
    replace_tables,
)
from balbot_node.share import robot_file
from harness import ROOT

pytestmark = [
    pytest.mark.graph,
    pytest.mark.skipif(bool(present_devices(robot_file())),
                       reason='robot hardware present: the drivers must not open it'),
]

TABLES = ROOT / 'docs' / 'parameters.md'


@pytest.fixture(scope='module')
def tables():
    return {table.node: table for table in parameter_table.collect()}


def test_the_documented_tables_are_what_the_running_nodes_describe(tables):
    generated = render([tables[node] for _, node in NODES])
    diff = check(TABLES.read_text(), generated)
    assert not diff, ('docs/parameters.md is stale: python -m balbot_node.parameter_table --write '
                      f'docs/parameters.md\n{diff}')


@pytest.mark.parametrize('node', [node for _, node in NODES])
def test_every_parameter_has_a_description_and_every_number_a_finite_range(tables, node):
    table = tables[node]
    assert table.parameters, f'{node} answered no parameters'
    assert not missing_descriptions(table), f'{node}: no description for {missing_descriptions(table)}'
    assert not missing_ranges(table), f'{node}: no FloatingPointRange/IntegerRange for {missing_ranges(table)}'
    unbounded = [p.name for p in table.parameters if p.low is not None and not all(map(math.isfinite, (p.low, p.high)))]
    assert not unbounded, f'{node}: a range without a physical bound for {unbounded} (issue 30)'


def test_rclpy_own_parameters_are_left_out(tables):
    names = {p.name for table in tables.values() for p in table.parameters}
    assert not names & {'use_sim_time', 'start_type_description_service'}
    assert not [name for name in names if name.startswith('qos_overrides.')]


def test_check_exits_1_with_a_diff_and_write_repairs_the_file(tables, tmp_path, monkeypatch):
    """--check as a user runs it (its own process, the nodes started again); --write in this process, its
    collection replaced by the module's (the same nodes, asked once): what it writes is what --check wants."""
    current = replace_tables(TABLES.read_text(), render([tables[node] for _, node in NODES]))
    row = next(line for line in current.splitlines() if line.startswith('| `fall_angle` |'))
    stale_row = '| `fall_angle` | double | `0.5` | stale | | no |'
    stale = tmp_path / 'parameters.md'
    stale.write_text(current.replace(row, stale_row))

    def run(*arguments):
        return subprocess.run([sys.executable, '-m', 'balbot_node.parameter_table', *arguments],
                              capture_output=True, text=True, timeout=180)

    checked = run('--check', str(stale))
    assert checked.returncode == 1, checked.stderr
    assert f'-{stale_row}' in checked.stdout and f'+{row}' in checked.stdout, checked.stdout
    assert 'differs' in checked.stderr, checked.stderr
    monkeypatch.setattr(parameter_table, 'collect', lambda params_file, timeout: [tables[n] for _, n in NODES])
    assert parameter_table.main(['--write', str(stale)]) == 0
    assert stale.read_text() == current
