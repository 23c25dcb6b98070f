"""Which IMU axis is forward, up and pitch: so any mounting works.

Axes are given as signed names such as ``'+x'`` or ``'-z'``. The defaults
are REP-103 ``imu_link`` axes (x forward, z up, pitch about +y). With them
the accelerometer tilt is θ_acc = atan2(−a_forward, a_up): at rest, tilted
forward by θ, the IMU reads a_forward = −g sinθ and a_up = g cosθ.

kalman_node reads a mounting this way; the robot emulator (balbot_sim) writes
one, with :meth:`ImuAxes.from_body`, so both speak of the same wiring.
"""

import math

_INDEX = {'x': 0, 'y': 1, 'z': 2}


def parse_axis(spec):
    """(index, sign) for ``'+x'``, ``'-y'``, ``'z'``...

    :raises ValueError: not one of the six signed axes.
    """
    text = str(spec).strip().lower()
    sign = -1.0 if text.startswith('-') else 1.0
    name = text.lstrip('+-')
    if name not in _INDEX or len(text) - len(name) > 1:
        raise ValueError(f"axis '{spec}' must be one of +x, -x, +y, -y, +z, -z")
    return _INDEX[name], sign


class ImuAxes:
    """Maps a raw IMU sample onto the body's forward, up and pitch axes."""

    def __init__(self, forward='+x', up='+z', pitch='+y'):
        self.forward = parse_axis(forward)
        self.up = parse_axis(up)
        self.pitch = parse_axis(pitch)
        if len({self.forward[0], self.up[0], self.pitch[0]}) != 3:
            raise ValueError(f'forward {forward}, up {up} and pitch {pitch} must be three different axes')

    def from_body(self, forward, left, up):
        """The chip-axis vector (x, y, z) of a body vector given by its forward, left and up components.

        The body's left axis is the pitch axis: a positive pitch rate is a rotation about it (REP-103).
        """
        chip = [0.0, 0.0, 0.0]
        for (index, sign), value in ((self.forward, forward), (self.pitch, left), (self.up, up)):
            chip[index] = sign * value
        return chip

    def pitch_rate(self, rate):
        """Body pitch rate from the gyro vector [rad/s]."""
        index, sign = self.pitch
        return sign * rate[index]

    def accel_tilt(self, accel):
        """θ_acc from the accelerometer vector [rad]."""
        forward = self.forward[1] * accel[self.forward[0]]
        up = self.up[1] * accel[self.up[0]]
        return math.atan2(-forward, up)
