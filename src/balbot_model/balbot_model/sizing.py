"""Motor sizing of §2 (eq. 1-3).

The paper's eq. 1 prints the mass as 5 kg; the robot is 0.5 kg and its
result, 0.0342 N·m, uses 0.5 (REFERENCE §1). §2.2.1's "0.171 Nm" is
0.0171 N·m per motor. Eq. 2 then prints 0.759 W where 0.0171 N·m at
400 rpm is 0.716 W; :func:`size_motor` computes the numbers afresh.
"""

import math
from dataclasses import dataclass

from balbot_model.units import RPM


@dataclass(frozen=True)
class MotorSizing:
    """Results of eq. 1-3, SI.

    :param total_torque: t_max = m g l sin θ_max, eq. 1 [N·m].
    :param torque_per_motor: t_max / number of motors [N·m].
    :param power: P = t ω per motor, eq. 2 [W].
    :param motor_power: P / η, eq. 3 [W].
    """

    total_torque: float
    torque_per_motor: float
    power: float
    motor_power: float


PAPER_MAX_TILT = math.radians(5.0)  # §2.1, θ_max
PAPER_SPEED = 400 * RPM  # §2.1, "normal RC toy car speed"


def size_motor(mass=0.5, com_height=0.08, max_tilt=PAPER_MAX_TILT, speed=PAPER_SPEED,
               gravity=9.8, gear_efficiency=0.8, motors=2):
    """Eq. 1-3 with the paper's design targets as defaults.

    :param mass: m [kg]. :param com_height: l [m]. :param max_tilt: θ_max [rad].
    :param speed: target wheel speed [rad/s]. :param gravity: g [m/s²].
    :param gear_efficiency: η [-]. :param motors: number of motors [-].
    """
    total = mass * gravity * com_height * math.sin(max_tilt)
    per_motor = total / motors
    power = per_motor * speed
    return MotorSizing(total, per_motor, power, power / gear_efficiency)
