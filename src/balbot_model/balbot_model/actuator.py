"""From commanded to applied wheel torque: the drive's cap, lag and motor limits.

The chain a torque command goes through before it reaches the wheels::

    τ_cmd ──cap ±torque_limit──▶ first-order lag (actuator_time_constant) ──▶
          per-motor clip to what ±battery_voltage drives at φ̇ − θ̇ ──▶ τ0

The cap is the controller's own limit (A.2 ``t_sat``); the lag is the paper's
Simulink actuator transfer function (§6.3); the clip is the geared DC motor of
Table 2 (:class:`~balbot_model.motor.GearedMotor`): with the voltage pinned at
±V, back-EMF leaves less torque the faster the wheel turns relative to the
body. The paper's simulation had no such clip (§6.3, §7).

Pure functions of numpy arrays; they broadcast, so a batch of robots or one
robot in a ROS node use the same code.
"""

import math

import numpy as np

from balbot_model.motor import GearedMotor


def stall_limited_torque(robot):
    """Largest total τ0 the drive can give: both motors' stall torque on the
    battery, within ``drive.torque_limit`` [N·m]. lqr_node saturates here by
    default, so analyze counts saturation against the same figure.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    """
    stall = robot.motor.count * GearedMotor(robot.motor).stall_torque(robot.drive.battery_voltage)
    return min(stall, robot.drive.torque_limit)


def capped_torque(commanded, drive):
    """The commanded total torque τ0 limited to ±``drive.torque_limit`` [N·m].

    :param commanded: total wheel torque asked for [N·m].
    :param drive: :class:`~balbot_model.params.DriveParameters`.
    """
    return np.clip(commanded, -drive.torque_limit, drive.torque_limit)


def applied_torque(commanded, relative_speed, motor, drive, battery_voltage=None):
    """Total torque τ0 the motors put on the wheels for a commanded τ0 [N·m].

    The command is capped (:func:`capped_torque`), split evenly over the
    ``motor.params.count`` motors, and each motor's share is clipped to what
    ±battery voltage can drive at this relative speed (back-EMF, eq. of
    :mod:`balbot_model.motor`). The lag, which has state, is :func:`lag_step`.

    :param commanded: total wheel torque asked for (after any lag) [N·m].
    :param relative_speed: wheel speed relative to the body, φ̇ − θ̇ [rad/s].
    :param motor: :class:`~balbot_model.motor.GearedMotor`.
    :param drive: :class:`~balbot_model.params.DriveParameters`.
    :param battery_voltage: supply [V], scalar or per robot; default
        ``drive.battery_voltage``.
    """
    voltage = drive.battery_voltage if battery_voltage is None else battery_voltage
    count = motor.params.count
    per_motor = motor.clip_torque(capped_torque(commanded, drive) / count, voltage, relative_speed)
    return count * per_motor


def lag_step(lagged, commanded, dt, time_constant):
    """Exact step of the first-order lag ẏ = (u − y)/T with u held [N·m].

    :param lagged: y at the start of the step [N·m].
    :param commanded: u, held over the step [N·m].
    :param dt: step [s].
    :param time_constant: T [s]; 0 passes the command straight through.
    """
    if time_constant <= 0.0:
        return np.asarray(commanded, dtype=float) + 0.0 * np.asarray(lagged, dtype=float)
    decay = math.exp(-dt / time_constant)
    return commanded + (lagged - commanded) * decay
