"""Geared DC motor model from Table 2 (A-Max 16 with a 9.1:1 gearhead).

Quasi-static armature (L_a/R_a = 37 µs is far below every loop period)::

    i = (V − ω_m / k_n) / R_a          ω_m = N·ω, the motor shaft speed
    τ_wheel = η · N · k_t · i          per motor, at the wheel

The robot emulator keeps the armature's own dynamics,
L_a di/dt = V − ω_m/k_n − R_a i (:meth:`GearedMotor.current_step`), whose
steady state is the line above.

ω is the wheel's speed *relative to the body*, φ̇ − θ̇: the motor sits in the
body, so back-EMF follows the relative speed. η is applied both ways (a
simplification: a gearhead back-driven is less efficient still).
"""

import math

import numpy as np


class GearedMotor:
    """One motor with its gearhead, seen from the wheel it drives.

    :param motor: :class:`~balbot_model.params.MotorParameters`.
    """

    def __init__(self, motor):
        self.params = motor
        self.torque_per_volt_at_stall = (
            motor.gear_efficiency * motor.gear_ratio * motor.torque_constant / motor.terminal_resistance
        )
        self.back_emf_per_wheel_speed = motor.gear_ratio / motor.speed_constant  # V per rad/s at the wheel

    def wheel_torque(self, voltage, relative_speed):
        """Torque at the wheel for a terminal voltage [N·m].

        :param voltage: terminal voltage [V].
        :param relative_speed: φ̇ − θ̇ [rad/s].
        """
        return self.torque_per_volt_at_stall * (voltage - self.back_emf_per_wheel_speed * relative_speed)

    def voltage_for_torque(self, torque, relative_speed):
        """Terminal voltage that gives ``torque`` at the wheel [V] (the inverse).

        :param torque: wanted wheel torque [N·m].
        :param relative_speed: φ̇ − θ̇ [rad/s]; its back-EMF is fed forward.
        """
        return torque / self.torque_per_volt_at_stall + self.back_emf_per_wheel_speed * relative_speed

    def current(self, voltage, relative_speed):
        """Armature current [A]."""
        back_emf = self.back_emf_per_wheel_speed * relative_speed
        return (voltage - back_emf) / self.params.terminal_resistance

    @property
    def electrical_time_constant(self):
        """L_a / R_a [s]."""
        return self.params.terminal_inductance / self.params.terminal_resistance

    def current_step(self, current, voltage, relative_speed, dt):
        """Armature current after ``dt`` [s] with the voltage and speed held over it [A].

        The exact solution of L_a di/dt = V − ω_m/k_n − R_a i: it relaxes towards
        :meth:`current` with :attr:`electrical_time_constant`.
        """
        steady = self.current(voltage, relative_speed)
        return steady + (current - steady) * math.exp(-dt / self.electrical_time_constant)

    def torque_from_current(self, current):
        """Wheel torque of an armature current [N·m]."""
        return self.params.gear_efficiency * self.params.gear_ratio * self.params.torque_constant * current

    def stall_torque(self, voltage):
        """Wheel torque at zero speed [N·m]."""
        return self.wheel_torque(voltage, 0.0)

    def no_load_speed(self, voltage):
        """Wheel speed at which the torque reaches zero [rad/s]."""
        return voltage / self.back_emf_per_wheel_speed

    def torque_limits(self, supply_voltage, relative_speed):
        """(lowest, highest) wheel torque the supply allows at this speed [N·m]."""
        low = self.wheel_torque(-supply_voltage, relative_speed)
        high = self.wheel_torque(supply_voltage, relative_speed)
        return low, high

    def clip_torque(self, torque, supply_voltage, relative_speed):
        """``torque`` limited to what ±supply_voltage can produce [N·m]."""
        low, high = self.torque_limits(supply_voltage, relative_speed)
        return np.clip(torque, low, high)
