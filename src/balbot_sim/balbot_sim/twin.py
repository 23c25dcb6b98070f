"""The simulated twin: nonlinear model, actuators, push, hold and fall.

Plain Python; :mod:`balbot_sim.sim_node` is its ROS adapter. The body follows
:class:`balbot_model.dynamics.WheeledPendulum`, integrated with fixed RK4
steps of ``physics_step``. Each wheel's torque command goes through

1. a first-order lag of ``drive.actuator_time_constant`` (§6.3: the paper's
   Simulink passes the controller torque through a first-order transfer
   function because the motors were not modelled), then
2. what the motor can do: ±battery voltage less back-EMF at the wheel's
   speed relative to the body (:class:`balbot_model.motor.GearedMotor`),
   and at most ``drive.torque_limit`` / 2 per wheel.
"""

import math
from dataclasses import dataclass

import numpy as np

from balbot_model.dynamics import PHI_DOT, THETA, THETA_DOT, WheeledPendulum, rk4_components
from balbot_model.motor import GearedMotor


@dataclass
class Push:
    """A horizontal push on the body (the A.2 disturbance force).

    :param force: + forward [N]. :param duration: [s].
    :param height: above the axle along the body [m] (A.2: L_f = 0.1 m).
    """

    force: float
    duration: float
    height: float


class Twin:
    """One simulated robot.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param initial_state: x0 = [φ, θ, φ̇, θ̇] [rad, rad, rad/s, rad/s].
    :param physics_step: integration step [s].
    :param ground_contact_angle: |θ| at which the body lies on the ground [rad].
    """

    def __init__(self, robot, initial_state, physics_step=0.001, ground_contact_angle=math.pi / 2):
        self.robot = robot
        self.dynamics = WheeledPendulum(robot.body)
        self.motor = GearedMotor(robot.motor)
        self.initial_state = np.asarray(initial_state, dtype=float)
        self.physics_step = physics_step
        self.ground_contact_angle = ground_contact_angle
        self.reset()

    def reset(self):
        """Back to the initial state, held, unpushed, standing."""
        self.state = self.initial_state.copy()
        self.time = 0.0
        self.held = True
        self.fallen = False
        self.wheel_torque = np.zeros(2)  # lagged per-wheel command [N·m]
        self.applied = np.zeros(2)  # after the motor limits [N·m]
        self.push = None
        self.push_until = -1.0
        self.accelerations = np.zeros(2)

    def release(self):
        """Let go of the robot, as a hand does once the estimator is ready."""
        self.held = False

    def start_push(self, push):
        self.push = push
        self.push_until = self.time + push.duration

    def detect_fall(self):
        """True once the body touches the ground."""
        return abs(self.state[THETA]) >= self.ground_contact_angle

    def relative_wheel_speed(self):
        """φ̇ − θ̇, what the motors and encoders see [rad/s]."""
        return self.state[PHI_DOT] - self.state[THETA_DOT]

    def motor_limited(self, torques):
        """Per-wheel torques within the battery/back-EMF and torque limits [N·m]."""
        drive = self.robot.drive
        low, high = self.motor.torque_limits(drive.battery_voltage, float(self.relative_wheel_speed()))
        cap = drive.torque_limit / self.robot.motor.count
        return [min(max(min(max(torque, low), high), -cap), cap) for torque in torques]

    def step(self, commanded):
        """Advance one physics step with per-wheel commands ``commanded`` [N·m].

        On floats rather than arrays (:meth:`WheeledPendulum.accelerations`): a step with
        numpy arrays of two and four took 200 µs, most of it building them.
        """
        dt = self.physics_step
        tau = self.robot.drive.actuator_time_constant
        blend = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
        lagged = [old + blend * (float(new) - old) for old, new in zip(self.wheel_torque.tolist(), commanded,
                                                                        strict=True)]
        self.wheel_torque = np.array(lagged)
        self.applied = np.array(self.motor_limited(lagged))
        if self.held or self.fallen:
            self.accelerations = np.zeros(2)
            self.time += dt
            return
        force, height = self.push_load()
        total = float(self.applied.sum())
        state = self.state.tolist()
        start = self.dynamics.accelerations(state[THETA], state[PHI_DOT], state[THETA_DOT], total, force, height)
        self.accelerations = np.array(start)
        self.state = np.array(rk4_components(self.dynamics, state, total, dt, force, height, start=start))
        self.time += dt
        if self.detect_fall():
            self.fallen = True
            self.state[THETA] = math.copysign(self.ground_contact_angle, self.state[THETA])
            self.state[PHI_DOT:] = 0.0

    def push_load(self):
        """(force [N], height [m]) acting during this step."""
        if self.push is None or self.time >= self.push_until:
            return 0.0, 0.0
        return self.push.force, self.push.height

    def advance(self, duration, commanded):
        """Integrate ``duration`` seconds in whole physics steps; returns the count."""
        steps = int(round(duration / self.physics_step))
        for _ in range(steps):
            self.step(commanded)
        return steps
