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

    def generalized_forces(self, cos_theta, phi_dot, theta_dot, torque, push_force=0.0, push_height=0.0):
        """Right-hand side of eq. 21 less c and g: eq. 22-24 plus a push, as (φ-row, θ-row) [N·m].

        Component-wise, like :meth:`accelerations`.

        :param cos_theta: cos θ, the push's lever.
        :param phi_dot: φ̇ [rad/s]. :param theta_dot: θ̇ [rad/s].
        :param torque: τ0, total motor torque on the wheels [N·m].
        :param push_force: horizontal force on the body, + forward [N] (the
            A.2 disturbance, horizontal component).
        :param push_height: where it acts, above the axle along the body [m].
        """
        hinge = self.body.bearing_damping * (phi_dot - theta_dot)
        floor = self.body.rolling_damping * phi_dot
        # A horizontal force F at height h on the body does virtual work
        # F·δx_point with x_point = Rφ + h sinθ.
        push_phi = push_force * self.body.wheel_radius
        push_theta = push_force * push_height * cos_theta
        return torque - hinge - floor + push_phi, -torque + hinge + push_theta

    def accelerations(self, theta, phi_dot, theta_dot, torque, push_force=0.0, push_height=0.0):
        """(φ̈, θ̈) from eq. 21 solved for q̈ [rad/s²], arguments as :meth:`generalized_forces`.

        The state comes as components, floats for one robot or arrays over a batch, so one
        formula serves both: the twin integrates one robot 1000 times a second on floats,
        where indexing a state array and building the result cost ten times the arithmetic.
        Cramer's rule on the 2×2 M(θ) of :meth:`mass_matrix`, written out. ``np.sin`` and
        ``np.cos`` rather than ``math``'s: the same function for floats and arrays gives the
        same bits either way.
        """
        sin_theta, cos_theta = np.sin(theta), np.cos(theta)
        if type(theta) is float:  # not isinstance: numpy scalars are floats too, and slower at arithmetic
            sin_theta, cos_theta = float(sin_theta), float(cos_theta)
        force_phi, force_theta = self.generalized_forces(cos_theta, phi_dot, theta_dot, torque, push_force,
                                                         push_height)
        # θ̇·θ̇, not θ̇**2: on a float ** is C pow, which here is not always the correctly rounded
        # square that numpy computes for arrays.
        rhs_phi = force_phi + self.coupling * sin_theta * (theta_dot * theta_dot)
        rhs_theta = force_theta + self.gravity_term * sin_theta
        a, d = self.wheel_term, self.body_term
        b = self.coupling * cos_theta - self.body.geared_rotor_inertia
        determinant = a * d - b * b
        return (d * rhs_phi - b * rhs_theta) / determinant, (a * rhs_theta - b * rhs_phi) / determinant

    def derivative(self, state, torque, push_force=0.0, push_height=0.0):
        """ẋ = f(x, τ0) for the state vector(s) documented above, shape (..., 4)."""
        state = np.asarray(state, dtype=float)
        phi_ddot, theta_ddot = np.broadcast_arrays(*self.accelerations(
            state[..., THETA], state[..., PHI_DOT], state[..., THETA_DOT], torque, push_force, push_height))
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


def rk4_components(dynamics, state, torque, dt, push_force=0.0, push_height=0.0, start=None):
    """One classical Runge-Kutta step with τ0 and the push held over ``dt``, component-wise.

    ẋ = (φ̇, θ̇, φ̈, θ̈) and f does not depend on φ, so each stage k_i is its state's rates
    and :meth:`WheeledPendulum.accelerations` there; the stages' φ is never needed.
    Written out rather than over arrays: one robot's step is then arithmetic on floats.

    :param state: (φ, θ, φ̇, θ̇), floats or arrays over a batch.
    :param start: (φ̈, θ̈) at ``state`` if the caller has them already (the twin
        needs them for the IMU), saving one of the four evaluations.
    :returns: the state after the step, as components.
    """

    def accelerations(theta, phi_dot, theta_dot):
        return dynamics.accelerations(theta, phi_dot, theta_dot, torque, push_force, push_height)

    phi, theta, phi_dot, theta_dot = state
    half = 0.5 * dt
    phi_ddot1, theta_ddot1 = accelerations(theta, phi_dot, theta_dot) if start is None else start
    phi_dot2, theta_dot2 = phi_dot + half * phi_ddot1, theta_dot + half * theta_ddot1
    phi_ddot2, theta_ddot2 = accelerations(theta + half * theta_dot, phi_dot2, theta_dot2)
    phi_dot3, theta_dot3 = phi_dot + half * phi_ddot2, theta_dot + half * theta_ddot2
    phi_ddot3, theta_ddot3 = accelerations(theta + half * theta_dot2, phi_dot3, theta_dot3)
    phi_dot4, theta_dot4 = phi_dot + dt * phi_ddot3, theta_dot + dt * theta_ddot3
    phi_ddot4, theta_ddot4 = accelerations(theta + dt * theta_dot3, phi_dot4, theta_dot4)
    sixth = dt / 6.0
    return (phi + sixth * (phi_dot + 2.0 * phi_dot2 + 2.0 * phi_dot3 + phi_dot4),
            theta + sixth * (theta_dot + 2.0 * theta_dot2 + 2.0 * theta_dot3 + theta_dot4),
            phi_dot + sixth * (phi_ddot1 + 2.0 * phi_ddot2 + 2.0 * phi_ddot3 + phi_ddot4),
            theta_dot + sixth * (theta_ddot1 + 2.0 * theta_ddot2 + 2.0 * theta_ddot3 + theta_ddot4))


def rk4_step(dynamics, state, torque, dt, push_force=0.0, push_height=0.0):
    """:func:`rk4_components` for state array(s) of shape (..., 4)."""
    components = np.moveaxis(np.asarray(state, dtype=float), -1, 0)
    return np.stack(rk4_components(dynamics, tuple(components), torque, dt, push_force, push_height), axis=-1)
