"""Linearization at the upright equilibrium (§3.2.2, §3.4) and §4's checks.

With cos θ ≈ 1 and sin θ ≈ θ, eq. 21-24 become eq. 25-26::

    E q̈ + F q̇ + G θ = H τ0

and the state-space model of eq. 29-32 for x = [φ, θ, φ̇, θ̇]::

    ẋ = A x + B τ0,   y = C x = [x_wheel, θ] = [Rφ, θ]

Eq. 29 prints the input column as −E⁻¹H; the paper's own code (A.1) and
Table 3 use +E⁻¹H, which is also what eq. 25 gives. We follow eq. 25.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LinearModel:
    """Matrices of eq. 26 and eq. 29-32 (SI)."""

    E: np.ndarray
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    def state_space(self):
        """python-control ``StateSpace`` with outputs [x_wheel, θ]."""
        import control  # here, not at the top: the nodes linearize, and python-control takes seconds to import

        return control.ss(self.A, self.B, self.C, np.zeros((2, 1)))


def linearize(dynamics):
    """E, F, G, H and A, B, C for a :class:`~balbot_model.dynamics.WheeledPendulum`."""
    body = dynamics.body
    E = dynamics.mass_matrix(0.0)
    F = np.array(
        [
            [body.rolling_damping + body.bearing_damping, -body.bearing_damping],
            [-body.bearing_damping, body.bearing_damping],
        ]
    )
    G = np.array([[0.0], [-dynamics.gravity_term]])
    H = np.array([[1.0], [-1.0]])
    E_inv = np.linalg.inv(E)
    A = np.zeros((4, 4))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 1:2] = -E_inv @ G
    A[2:4, 2:4] = -E_inv @ F
    B = np.zeros((4, 1))
    B[2:4] = E_inv @ H
    C = np.array([[body.wheel_radius, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    return LinearModel(E=E, F=F, G=G, H=H, A=A, B=B, C=C)


def controllability_rank(model):
    """Rank of Cont = [B AB A²B A³B] (eq. 33)."""
    import control

    return int(np.linalg.matrix_rank(control.ctrb(model.A, model.B)))


def observability_rank(model):
    """Rank of O = [C; CA; CA²; CA³] (eq. 34)."""
    import control

    return int(np.linalg.matrix_rank(control.obsv(model.A, model.C)))
