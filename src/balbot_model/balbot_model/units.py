"""Units accepted in parameter files, and their conversion to SI.

Parameter files state every value with its unit, as the paper does (g, mm,
g·cm², mN·m/A, rpm/V, degrees). Loading converts to SI and radians (REP-103);
nothing downstream of :mod:`balbot_model.params` ever sees another unit.
"""

import math

DEG = math.pi / 180.0
RPM = 2.0 * math.pi / 60.0

#: unit spelling -> (dimension, factor to the SI unit of that dimension)
UNITS = {
    '1': ('dimensionless', 1.0),
    'kg': ('mass', 1.0),
    'g': ('mass', 1e-3),
    'm': ('length', 1.0),
    'cm': ('length', 1e-2),
    'mm': ('length', 1e-3),
    'kg*m^2': ('inertia', 1.0),
    'g*cm^2': ('inertia', 1e-7),
    'g*mm^2': ('inertia', 1e-9),
    'N*m*s/rad': ('rotational_damping', 1.0),
    'm/s^2': ('acceleration', 1.0),
    'N*m': ('torque', 1.0),
    'mN*m': ('torque', 1e-3),
    'ohm': ('resistance', 1.0),
    'H': ('inductance', 1.0),
    'mH': ('inductance', 1e-3),
    'N*m/A': ('torque_constant', 1.0),
    'mN*m/A': ('torque_constant', 1e-3),
    'rad/s/V': ('speed_constant', 1.0),
    'rpm/V': ('speed_constant', RPM),
    'V': ('voltage', 1.0),
    'A': ('current', 1.0),
    's': ('time', 1.0),
    'ms': ('time', 1e-3),
    'Hz': ('frequency', 1.0),
    'rad': ('angle', 1.0),
    'deg': ('angle', DEG),
    'rad/s': ('angular_rate', 1.0),
    'deg/s': ('angular_rate', DEG),
    'rad/s^2': ('angular_acceleration', 1.0),
    'deg/s^2': ('angular_acceleration', DEG),
    'rad^2': ('angle_variance', 1.0),
    'deg^2': ('angle_variance', DEG**2),
    '(rad/s)^2': ('rate_variance', 1.0),
    '(deg/s)^2': ('rate_variance', DEG**2),
    'counts/rev': ('resolution', 1.0),
}


def to_si(value, unit, dimension):
    """Convert ``value`` given in ``unit`` to the SI unit of ``dimension``.

    :raises ValueError: the unit is unknown or of another dimension.
    """
    if unit not in UNITS:
        raise ValueError(f"unknown unit '{unit}'")
    unit_dimension, factor = UNITS[unit]
    if unit_dimension != dimension:
        allowed = sorted(u for u, (d, _) in UNITS.items() if d == dimension)
        raise ValueError(f"unit '{unit}' is a {unit_dimension}, expected a {dimension} ({', '.join(allowed)})")
    return value * factor
