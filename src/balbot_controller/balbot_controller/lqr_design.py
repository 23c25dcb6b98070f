"""LQR design (§5, eq. 35-36, Table 3).

The continuous algebraic Riccati equation AᵀX + XA − XBR⁻¹BᵀX + Q = 0 is
solved by scipy's ``solve_continuous_are``, and K = R⁻¹BᵀX: exactly what
python-control's ``lqr`` computes where slycot is absent (0.10.2, its
``care`` with method 'scipy'), to the last bit for the weights tested
(test_table3). Not through python-control itself: importing it (scipy.signal,
scipy.stats, matplotlib) took 2.3 s of every lqr_node start here, the rest of
the node 0.4 s. The analysis tools keep using python-control.

Sign convention: python-control's ``lqr`` returns K for u = −Kx, and so do
we (:attr:`LqrDesign.gain`). The paper's MATLAB code writes
``K = -lqr(A,B,Q,R)`` and applies u = +Kx, so Table 3 lists −K
(:attr:`LqrDesign.paper_gain`): [1.0000 57.4808 −0.1385 7.7517] for the first
row is our K = [−1.0000 −57.4808 0.1385 −7.7517].
"""

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import yaml


class WeightError(ValueError):
    """LQR weights that cannot define a regulator; the message says why."""


@dataclass(frozen=True)
class LqrDesign:
    """Result of :func:`design_lqr`.

    :param gain: K, shape (4,), for u = −K x [N·m per state unit].
    :param riccati: S, the Riccati solution.
    :param closed_loop_poles: eigenvalues of A − BK [1/s].
    """

    gain: np.ndarray
    riccati: np.ndarray
    closed_loop_poles: np.ndarray

    @property
    def paper_gain(self):
        """Table 3's K, for u = +K x."""
        return -self.gain


def validate_weights(state_weights, input_weight):
    """(Q, R) as arrays, or :class:`WeightError` with the reason."""
    weights = np.asarray(state_weights, dtype=float)
    if weights.shape != (4,):
        raise WeightError(f'state_weights needs 4 values for [phi, theta, phi_dot, theta_dot], got {weights.shape}')
    if not np.all(np.isfinite(weights)) or not math.isfinite(float(input_weight)):
        raise WeightError('weights must be finite numbers')
    if np.any(weights < 0.0):
        raise WeightError(f'state_weights must be >= 0 (Q positive semi-definite), got {weights.tolist()}')
    if float(input_weight) <= 0.0:
        raise WeightError(f'input_weight must be > 0 (R positive definite), got {input_weight}')
    return np.diag(weights), np.array([[float(input_weight)]])


def design_lqr(linear_model, state_weights=(1.0, 1.0, 1.0, 1.0), input_weight=1.0):
    """LQR for ẋ = Ax + Bτ0 (eq. 31) with Q = diag(state_weights), R = input_weight.

    Defaults are eq. 35-36 (Q = I4, R = 1).

    :raises WeightError: invalid weights, or no stabilizing solution for them
        (e.g. a zero weight on θ leaves an unstable mode undetectable).
    """
    Q, R = validate_weights(state_weights, input_weight)
    A, B = linear_model.A, linear_model.B
    try:
        S = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (ValueError, np.linalg.LinAlgError) as error:
        raise WeightError(f'no stabilizing LQR for these weights: {error}') from error
    K = np.linalg.solve(R, B.T @ S).reshape(4)
    poles = np.linalg.eigvals(A - B @ K.reshape(1, 4))
    if not np.all(np.real(poles) < 0.0):
        raise WeightError(f'weights give an unstable closed loop (poles {poles})')
    return LqrDesign(gain=K, riccati=np.asarray(S), closed_loop_poles=poles)


def robot_file_lqr_weights():
    """(state_weights, input_weight) of lqr_node in the robot file (config/balbot.yaml), or None if not set."""
    from balbot_node.share import robot_file  # here: only the default weight source needs balbot_node

    document = yaml.safe_load(robot_file().read_text())
    node = (document.get('/**/lqr_node') or {}).get('ros__parameters', {})
    if 'state_weights' not in node and 'input_weight' not in node:
        return None
    return node.get('state_weights'), node.get('input_weight')


def shipped_gain(nominal, weights='robot-file'):
    """K (u = −Kx) of the controller the robot runs, and the weights it was designed with.

    lqr_node designs ``design_lqr(linearize(WheeledPendulum(robot.body)),
    state_weights, input_weight)`` on its parameter set, with the weights of
    its ROS parameters; their defaults are the set's ``controller`` weights
    (Q = I, R = 1, eq. 35-36), and the robot file overrides them with weights
    tuned for the motors (docs/paper.md: Q = I asks for ~100× the torque
    they give and never settles).

    :param nominal: the nominal :class:`~balbot_model.params.RobotParameters`.
    :param weights: ``'robot-file'`` (what lqr_node runs on the robot and the
        twin; falls back to the set's where the robot file sets none) or
        ``'parameter-set'`` (the set's own, as region_of_attraction's "paper
        design").
    :returns: (gain shape (4,), dict of the weights and where they came from).
    """
    state_weights, input_weight = nominal.controller.state_weights, nominal.controller.input_weight
    origin = 'parameter set (controller.state_weights, controller.input_weight)'
    if weights == 'robot-file':
        found = robot_file_lqr_weights()
        if found is not None:
            state_weights = found[0] if found[0] is not None else state_weights
            input_weight = found[1] if found[1] is not None else input_weight
            origin = 'robot file (config/balbot.yaml, lqr_node)'
    elif weights != 'parameter-set':
        raise ValueError(f"weights must be 'robot-file' or 'parameter-set', got {weights!r}")
    from balbot_model.dynamics import WheeledPendulum  # here: lqr_node designs from its own linear model
    from balbot_model.linearization import linearize

    design = design_lqr(linearize(WheeledPendulum(nominal.body)), state_weights, float(input_weight))
    return design.gain, {'state_weights': [float(w) for w in state_weights], 'input_weight': float(input_weight),
                         'from': origin}
