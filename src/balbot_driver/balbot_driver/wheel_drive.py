"""Wheel torque -> motor duty cycle through the motor model of balbot_model.

For each wheel, :meth:`balbot_model.motor.GearedMotor.voltage_for_torque`
gives the terminal voltage that produces the wanted torque at the wheel's
current speed relative to the body (the back-EMF is fed forward); dividing
by the battery voltage gives the duty cycle the H-bridge applies.
"""

import math

from balbot_model.motor import GearedMotor


class WheelDrive:
    """Torque-to-duty conversion for one geared motor behind an H-bridge.

    :param motor: :class:`balbot_model.params.MotorParameters` of one motor.
    :param battery_voltage: supply voltage the H-bridge switches [V].
    """

    def __init__(self, motor, battery_voltage):
        if not (math.isfinite(battery_voltage) and battery_voltage > 0.0):
            raise ValueError(f'battery_voltage must be > 0 V, got {battery_voltage}')
        self.motor = GearedMotor(motor)
        self.battery_voltage = battery_voltage

    def voltage(self, torque, relative_speed):
        """Terminal voltage for ``torque`` [N·m] at ``relative_speed`` φ̇ − θ̇ [rad/s], in V."""
        return self.motor.voltage_for_torque(torque, relative_speed)

    def duty(self, torque, relative_speed):
        """(duty in [-1, 1], saturated) for ``torque`` [N·m] at ``relative_speed`` [rad/s]."""
        duty = self.voltage(torque, relative_speed) / self.battery_voltage
        return max(-1.0, min(1.0, duty)), abs(duty) > 1.0
