"""The nonlinear model: its Jacobian is (A, B), and it conserves energy."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from balbot_model import params
from balbot_model.dynamics import WheeledPendulum, rk4_components, rk4_step
from balbot_model.linearization import linearize

SETS = ['paper_a1', 'mr_struggles_v1_1', 'simulink_a2']


def numerical_jacobian(dynamics, step=1e-6):
    upright = np.zeros(4)
    A = np.zeros((4, 4))
    for i in range(4):
        delta = np.zeros(4)
        delta[i] = step
        A[:, i] = (dynamics.derivative(upright + delta, 0.0) - dynamics.derivative(upright - delta, 0.0)) / (2 * step)
    B = (dynamics.derivative(upright, step) - dynamics.derivative(upright, -step)) / (2 * step)
    return A, B.reshape(4, 1)


@pytest.mark.parametrize('name', SETS)
def test_jacobian_at_upright_equals_a_and_b(name):
    dynamics = WheeledPendulum(params.load(name).body)
    model = linearize(dynamics)
    A, B = numerical_jacobian(dynamics)
    np.testing.assert_allclose(A, model.A, rtol=1e-6, atol=1e-9 * np.abs(model.A).max())
    np.testing.assert_allclose(B, model.B, rtol=1e-6)


def frictionless(name):
    body = params.load(name).body
    return WheeledPendulum(body.__class__(**{**body.__dict__, 'rolling_damping': 0.0, 'bearing_damping': 0.0}))


@pytest.mark.parametrize('name', SETS)
def test_unforced_frictionless_model_conserves_energy(name):
    dynamics = frictionless(name)
    start = np.array([0.0, math.radians(20.0), 0.0, 0.0])
    solution = solve_ivp(lambda t, x: dynamics.derivative(x, 0.0), (0.0, 2.0), start,
                         method='DOP853', rtol=1e-12, atol=1e-12, dense_output=True)
    assert solution.success
    states = solution.sol(np.linspace(0.0, 2.0, 401)).T
    energy = dynamics.energy(states)
    scale = abs(dynamics.potential_energy(start))  # the energy exchanged on the way down
    assert np.abs(energy - energy[0]).max() / scale < 1e-6
    assert abs(states[-1, 1]) > math.radians(45.0), 'the pendulum must actually fall'


def test_energy_check_catches_the_papers_eq20_typo():
    """With eq. 20 as printed (−mRL sinθ instead of −mgL sinθ), energy drifts."""
    dynamics = frictionless('mr_struggles_v1_1')
    body = dynamics.body
    typo = WheeledPendulum(body)
    typo.gravity_term = body.mass * body.wheel_radius * body.com_height  # the misprint
    start = np.array([0.0, math.radians(20.0), 0.0, 0.0])
    solution = solve_ivp(lambda t, x: typo.derivative(x, 0.0), (0.0, 2.0), start, rtol=1e-10, atol=1e-12)
    energy = dynamics.energy(solution.y.T)
    assert np.abs(energy - energy[0]).max() / abs(dynamics.potential_energy(start)) > 1e-2


def test_damping_dissipates_energy():
    dynamics = WheeledPendulum(params.load('mr_struggles_v1_1').body)
    start = np.array([0.0, math.radians(20.0), 0.0, 0.0])
    solution = solve_ivp(lambda t, x: dynamics.derivative(x, 0.0), (0.0, 0.5), start, rtol=1e-10, atol=1e-12)
    energy = dynamics.energy(solution.y.T)
    assert np.all(np.diff(energy) <= 1e-12)


def test_model_broadcasts_over_a_batch():
    dynamics = WheeledPendulum(params.load('mr_struggles_v1_1').body)
    states = np.array([[0.0, 0.1, 0.0, 0.0], [0.2, -0.05, 1.0, 0.5]])
    torques = np.array([0.01, -0.02])
    batch = dynamics.derivative(states, torques)
    for i in range(2):
        np.testing.assert_allclose(batch[i], dynamics.derivative(states[i], torques[i]))


def test_one_robot_on_floats_steps_as_the_batch_does_bit_for_bit():
    """The twin's float path and the batch's array path are one formula: the same bits.

    Over 20000 random states with a push, which catches a float path that squares θ̇ with
    C pow (not always correctly rounded) where numpy's arrays multiply.
    """
    dynamics = WheeledPendulum(params.load('mr_struggles_v1_1').body)
    rng = np.random.default_rng(7)
    states = rng.uniform(-1.5, 1.5, (20000, 4)) * [1.0, 1.0, 20.0, 20.0]
    torque, force, height, dt = 0.03, 2.5, 0.1, 1e-3
    batch = rk4_step(dynamics, states, torque, dt, force, height)
    one_by_one = np.array([rk4_components(dynamics, state.tolist(), torque, dt, force, height) for state in states])
    np.testing.assert_array_equal(one_by_one, batch)
    accelerations = np.array([dynamics.accelerations(*state[1:].tolist(), torque, force, height) for state in states])
    np.testing.assert_array_equal(accelerations, dynamics.derivative(states, torque, force, height)[:, 2:])
