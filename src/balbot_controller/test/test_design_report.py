"""design_report --parameter-set: lqr_node's design for a set, beside the nominal one."""

import pytest

from balbot_controller import design_report
from balbot_controller.lqr_design import shipped_gain
from balbot_model import params


def test_the_design_for_a_set_is_lqr_nodes_and_moves_with_the_set(capsys):
    design_report.main(['--parameter-set', 'mr_struggles_v1_1_perturbed'])
    lines = capsys.readouterr().out.splitlines()
    gains = [line.split('K = [')[1].rstrip(']').split() for line in lines if 'K = [' in line]
    perturbed, nominal = ([float(v) for v in gain] for gain in gains)
    assert perturbed == pytest.approx(shipped_gain(params.load('mr_struggles_v1_1_perturbed'))[0], abs=5e-6)
    assert nominal == pytest.approx(shipped_gain(params.load('mr_struggles_v1_1'))[0], abs=5e-6)
    assert abs(perturbed[1]) > abs(nominal[1])  # a higher, heavier body asks for more torque per radian


def test_a_set_that_does_not_load_is_one_line_and_exit_2(capsys, tmp_path):
    with pytest.raises(SystemExit) as stop:
        design_report.main(['--parameter-set', str(tmp_path / 'missing.yaml')])
    assert stop.value.code == 2
    assert capsys.readouterr().err.count('\n') == 1
