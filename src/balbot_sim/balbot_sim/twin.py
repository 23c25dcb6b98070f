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

:class:`MotorDrivenTwin` is the same body driven by motor voltages, as the
robot emulator drives it.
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

    def drive(self, commanded, dt):
        """Per-wheel torques the actuators put on the wheels during the next step [N·m].

        Here the torque drive of the module docstring: ``commanded`` torques [N·m] through the lag and
        the motor's limits. :class:`MotorDrivenTwin` drives by voltage instead.
        """
        tau = self.robot.drive.actuator_time_constant
        blend = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
        lagged = [old + blend * (float(new) - old) for old, new in zip(self.wheel_torque.tolist(), commanded,
                                                                        strict=True)]
        self.wheel_torque = np.array(lagged)
        return self.motor_limited(lagged)

    def step(self, commanded):
        """Advance one physics step with per-wheel commands ``commanded`` (what :meth:`drive` takes).

        On floats rather than arrays (:meth:`WheeledPendulum.accelerations`): a step with
        numpy arrays of two and four took 200 µs, most of it building them.
        """
        dt = self.physics_step
        self.applied = np.array(self.drive(commanded, dt))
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


class MotorDrivenTwin(Twin):
    """The twin driven as the robot's motors are: by terminal voltage, not by torque.

    Each wheel's motor takes a terminal voltage (the motor controller's duty times the battery), or
    None while its bridge is open (coasting: no current). The voltage reaches the motor through a
    first-order lag of ``drive.actuator_time_constant``: what the paper's Simulink lag stands for
    (§6.3), everything between a command and the torque that the motor model leaves out, here in
    volts so that the motor's own limits stay exact. Its armature current follows
    L_a di/dt = V − back-EMF − R_a i at the wheel's speed relative to the body
    (:meth:`GearedMotor.current_step`), and the torque at the wheel is η·N·k_t·i. Voltages and
    torques are in each wheel's forward sense: how a motor is mounted is the caller's wiring. The
    controller's ``drive.torque_limit`` plays no part: on the robot it is not physics.

    The model is planar: the two wheels' torques add, and the yaw their difference would cause
    is not modelled.
    """

    def reset(self):
        super().reset()
        self.currents = [0.0] * self.robot.motor.count  # armature current per wheel [A]
        self.voltages = [0.0] * self.robot.motor.count  # lagged terminal voltage per wheel [V]

    def drive(self, voltages, dt):
        speed = float(self.relative_wheel_speed())
        tau = self.robot.drive.actuator_time_constant
        blend = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
        # An open bridge carries no current whatever the lag held; it starts again from 0 V.
        self.voltages = [0.0 if voltage is None else old + blend * (voltage - old)
                         for old, voltage in zip(self.voltages, voltages, strict=True)]
        self.currents = [0.0 if voltage is None else self.motor.current_step(current, lagged, speed, dt)
                         for current, voltage, lagged in zip(self.currents, voltages, self.voltages, strict=True)]
        return [self.motor.torque_from_current(current) for current in self.currents]
