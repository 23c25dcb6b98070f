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
