"""Nonlinear equations of motion of the wheeled inverted pendulum (§3.2).

State vector ``x``, all SI, REP-103 axes (x forward, y left, z up):

===== ====== ================================================ ======= ==================================
index symbol meaning                                          unit    sign
===== ====== ================================================ ======= ==================================
0     φ      wheel rotation from its start, absolute (eq. 4)  rad     + rolling forward; x_wheel = R·φ
1     θ      body pitch from upright                          rad     + top of the body leaning forward
2     φ̇      wheel rate                                       rad/s   as φ
3     θ̇      body pitch rate                                  rad/s   as θ
===== ====== ================================================ ======= ==================================

Both angles are rotations about +y, which is the paper's "clockwise" seen
from the robot's right side. Input ``τ0`` is the total motor torque on the
wheels about +y [N·m]; the body feels −τ0 (eq. 22-23).

The equations are eq. 21 with the corrections of REFERENCE §1 (the φ-row
Coriolis term is −mRL sinθ θ̇², the θ-row gravity term is −mgL sinθ)::

    M(θ) q̈ + c(θ, θ̇) + g(θ) = Q(τ0, q̇) + Q_push

    M = [[Iw + (mw + m)R² + Jr,  mRL cosθ − Jr],
         [mRL cosθ − Jr,        I + mL² + Jr]]
    c = [−mRL sinθ θ̇², 0],   g = [0, −mgL sinθ]
    Q = [τ0 − βm(φ̇ − θ̇) − βr φ̇,  −τ0 + βm(φ̇ − θ̇)]          (eq. 22-24)

Jr is the geared rotor inertia, which spins with φ̇ − θ̇ (zero in the
paper's models). All functions broadcast over leading axes, so one call
integrates a whole batch of robots.
"""

import numpy as np

PHI, THETA, PHI_DOT, THETA_DOT = range(4)
STATE_NAMES = ('phi', 'theta', 'phi_dot', 'theta_dot')


class WheeledPendulum:
    """Equations of motion for one :class:`~balbot_model.params.BodyParameters`."""

    def __init__(self, body):
        self.body = body
        b = body
        self.wheel_term = b.wheel_inertia + (b.wheel_mass + b.mass) * b.wheel_radius**2 + b.geared_rotor_inertia
        self.coupling = b.mass * b.wheel_radius * b.com_height
        self.body_term = b.body_inertia + b.mass * b.com_height**2 + b.geared_rotor_inertia
        self.gravity_term = b.mass * b.gravity * b.com_height

    def mass_matrix(self, theta):
        """M(θ) of eq. 21, shape (..., 2, 2) [kg·m²]."""
        theta = np.asarray(theta, dtype=float)
        off_diagonal = self.coupling * np.cos(theta) - self.body.geared_rotor_inertia
        matrix = np.empty(theta.shape + (2, 2))
        matrix[..., 0, 0] = self.wheel_term
        matrix[..., 0, 1] = off_diagonal
        matrix[..., 1, 0] = off_diagonal
        matrix[..., 1, 1] = self.body_term
        return matrix

    def generalized_forces(self, state, torque, push_force=0.0, push_height=0.0):
        """Right-hand side of eq. 21 less c and g: eq. 22-24 plus a push, as (φ-row, θ-row) [N·m].

        :param state: state vector(s), shape (..., 4), as an array.
        :param torque: τ0, total motor torque on the wheels [N·m].
        :param push_force: horizontal force on the body, + forward [N] (the
            A.2 disturbance, horizontal component).
        :param push_height: where it acts, above the axle along the body [m].
        """
        phi_dot, theta, theta_dot = state[..., PHI_DOT], state[..., THETA], state[..., THETA_DOT]
        hinge = self.body.bearing_damping * (phi_dot - theta_dot)
        floor = self.body.rolling_damping * phi_dot
        # A horizontal force F at height h on the body does virtual work
        # F·δx_point with x_point = Rφ + h sinθ.
        push_phi = push_force * self.body.wheel_radius
        push_theta = push_force * push_height * np.cos(theta)
        return torque - hinge - floor + push_phi, -torque + hinge + push_theta

    def accelerations(self, state, torque, push_force=0.0, push_height=0.0):
        """(φ̈, θ̈) from eq. 21 solved for q̈ [rad/s²], arguments as :meth:`generalized_forces`.

        Cramer's rule on the 2×2 M(θ) of :meth:`mass_matrix`, written out: building the matrix
        and stacking the rows cost more than the arithmetic for one state (the twin solves
        this 4000 times a second).
        """
        theta, theta_dot = state[..., THETA], state[..., THETA_DOT]
        force_phi, force_theta = self.generalized_forces(state, torque, push_force, push_height)
        sin_theta = np.sin(theta)
        rhs_phi = force_phi + self.coupling * sin_theta * theta_dot**2
        rhs_theta = force_theta + self.gravity_term * sin_theta
        a, d = self.wheel_term, self.body_term
        b = self.coupling * np.cos(theta) - self.body.geared_rotor_inertia
        determinant = a * d - b * b
        return (d * rhs_phi - b * rhs_theta) / determinant, (a * rhs_theta - b * rhs_phi) / determinant

    def derivative(self, state, torque, push_force=0.0, push_height=0.0):
        """ẋ = f(x, τ0) for the state vector documented above."""
        state = np.asarray(state, dtype=float)
        phi_ddot, theta_ddot = np.broadcast_arrays(*self.accelerations(state, torque, push_force, push_height))
        derivative = np.empty(phi_ddot.shape + (4,))
        derivative[..., :PHI_DOT] = state[..., PHI_DOT:]
        derivative[..., PHI_DOT] = phi_ddot
        derivative[..., THETA_DOT] = theta_ddot
        return derivative

    def kinetic_energy(self, state):
        """E_k of eq. 12 (plus the geared rotors' ½Jr(φ̇ − θ̇)²) [J]."""
        state = np.asarray(state, dtype=float)
        rates = state[..., PHI_DOT:]
        m = self.mass_matrix(state[..., THETA])
        return 0.5 * np.einsum('...i,...ij,...j->...', rates, m, rates)

    def potential_energy(self, state):
        """E_p of eq. 10, zero upright [J]."""
        theta = np.asarray(state, dtype=float)[..., THETA]
        return self.gravity_term * (np.cos(theta) - 1.0)

    def energy(self, state):
        """E_k + E_p [J]; conserved without friction and torque."""
        return self.kinetic_energy(state) + self.potential_energy(state)


def rk4_step(dynamics, state, torque, dt, push_force=0.0, push_height=0.0, start_derivative=None):
    """One classical Runge-Kutta step with τ0 and the push held over ``dt``.

    :param start_derivative: f(state) if the caller has it already (the twin
        needs it for the IMU), saving one of the four evaluations.
    """

    def f(x):
        return dynamics.derivative(x, torque, push_force, push_height)

    k1 = f(state) if start_derivative is None else start_derivative
    k2 = f(state + 0.5 * dt * k1)
    k3 = f(state + 0.5 * dt * k2)
    k4 = f(state + dt * k3)
    return state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
