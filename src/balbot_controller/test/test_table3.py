"""Table 3, §4 and eq. 1-3 of the paper, recomputed from the paper_a1 model."""

import math

import numpy as np
import pytest

from balbot_controller.design_report import TABLE3_SHAFT_MASSES_G, sweep_row
from balbot_controller.lqr_design import WeightError, design_lqr
from balbot_model.linearization import controllability_rank, observability_rank
from balbot_model.sizing import size_motor

# Table 3 as printed: m1 [g], L [m], K (u = +Kx).
TABLE3 = [
    (513.3, 0.0800, [1.0000, 57.4808, -0.1385, 7.7517]),
    (413.3, 0.0703, [1.0000, 51.3278, -0.1741, 6.6274]),
    (313.3, 0.0605, [1.0000, 44.8904, -0.2099, 5.4986]),
    (213.3, 0.0508, [1.0000, 38.1008, -0.2435, 4.3623]),
    (113.3, 0.0410, [1.0000, 30.8321, -0.2671, 3.2140]),
    (0.0, 0.0300, [1.0000, 21.5065, -0.2366, 1.8944]),
]


@pytest.mark.parametrize(('shaft_mass', 'expected'), list(zip(TABLE3_SHAFT_MASSES_G, TABLE3, strict=True)))
def test_table3_row_to_four_decimals(shaft_mass, expected):
    head_mass, com_height, gain = expected
    row = sweep_row(shaft_mass)
    assert row.head_mass * 1e3 == pytest.approx(head_mass, abs=1e-9)
    assert round(row.robot.body.com_height, 4) == pytest.approx(com_height, abs=1e-12)
    np.testing.assert_allclose(row.design.paper_gain, gain, atol=1e-4)


def test_python_control_sign_is_the_negative_of_the_papers():
    row = sweep_row(0.0)
    np.testing.assert_allclose(row.design.gain, -np.array(TABLE3[0][2]), atol=1e-4)
    closed = row.model.A - row.model.B @ row.design.gain.reshape(1, 4)
    assert np.all(np.linalg.eigvals(closed).real < 0.0)
    assert np.any(np.linalg.eigvals(row.model.A).real > 0.0), 'upright must be open-loop unstable'


@pytest.mark.parametrize('shaft_mass', TABLE3_SHAFT_MASSES_G)
def test_controllable_and_observable_across_the_sweep(shaft_mass):
    row = sweep_row(shaft_mass)
    assert controllability_rank(row.model) == 4
    assert observability_rank(row.model) == 4


def test_lqr_rejects_invalid_weights_with_a_reason():
    model = sweep_row(0.0).model
    with pytest.raises(WeightError, match='>= 0'):
        design_lqr(model, (1.0, -1.0, 1.0, 1.0), 1.0)
    with pytest.raises(WeightError, match='> 0'):
        design_lqr(model, (1.0, 1.0, 1.0, 1.0), 0.0)
    with pytest.raises(WeightError, match='finite'):
        design_lqr(model, (1.0, math.nan, 1.0, 1.0), 1.0)
    with pytest.raises(WeightError, match='4 values'):
        design_lqr(model, (1.0, 1.0, 1.0), 1.0)


def test_heavier_theta_weight_stiffens_the_tilt_gain():
    model = sweep_row(0.0).model
    base = design_lqr(model)
    stiff = design_lqr(model, (1.0, 100.0, 1.0, 1.0), 1.0)
    assert abs(stiff.gain[1]) > abs(base.gain[1])


def test_motor_sizing_eq1_to_eq3():
    sizing = size_motor()
    expected_torque = 0.5 * 9.8 * 0.08 * math.sin(math.radians(5.0))
    assert sizing.total_torque == pytest.approx(0.0342, abs=5e-5)
    assert sizing.total_torque == pytest.approx(expected_torque, rel=1e-12)
    assert sizing.torque_per_motor == pytest.approx(0.0171, abs=5e-5)
    assert sizing.power == pytest.approx(expected_torque / 2 * 400 / 60 * 2 * math.pi, rel=1e-12)
    assert sizing.motor_power == pytest.approx(sizing.power / 0.8, rel=1e-12)


@pytest.mark.parametrize(('state_weights', 'input_weight'), [
    ((1.0, 1.0, 1.0, 1.0), 1.0),  # eq. 35-36
    ((1e-6, 1e-3, 1e-5, 1e-5), 1.0),  # the robot file's
    ((2e-5, 1.5e-3, 3.7e-5, 1.76e-2), 1.0),
    ((1.0, 0.0, 1.0, 1.0), 1e-3),
    ((1e3, 10.0, 1.0, 1.0), 1e-3),
])
def test_the_design_is_python_controls_lqr(state_weights, input_weight):
    """design_lqr solves the Riccati equation with scipy, as python-control's lqr does without slycot."""
    import control

    from balbot_model import params
    from balbot_model.dynamics import WheeledPendulum
    from balbot_model.linearization import linearize

    for model in (sweep_row(0.0).model, linearize(WheeledPendulum(params.load('mr_struggles_v1_1').body))):
        ours = design_lqr(model, state_weights, input_weight)
        gain, riccati, poles = control.lqr(model.A, model.B, np.diag(state_weights), [[input_weight]])
        np.testing.assert_allclose(ours.gain, np.asarray(gain).ravel(), rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(ours.riccati, riccati, rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(np.sort_complex(ours.closed_loop_poles), np.sort_complex(poles), rtol=1e-9)
