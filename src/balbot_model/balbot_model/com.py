"""Body centre of mass and inertia from its head and shaft (§3.3, eq. 27-28).

The body is a point-mass head of mass m1 on top of a homogeneous shaft of
mass m2 (Fig. 11); m = m1 + m2. Heights are measured up from the axle.
"""


def com_height(mass, shaft_mass, head_height, shaft_height):
    """Eq. 27: L = L2/2 + (L1 + L2)/2 · m1/m [m].

    :param mass: m = m1 + m2 [kg].
    :param shaft_mass: m2 [kg].
    :param head_height: L1 [m].
    :param shaft_height: L2 [m].
    """
    head_mass = mass - shaft_mass
    return shaft_height / 2.0 + (head_height + shaft_height) / 2.0 * head_mass / mass


def paper_inertia(mass, shaft_mass, head_height, shaft_height):
    """Eq. 28: I = m1 (L1/2 + L2)² + m2 L2²/12 [kg·m²].

    The head term is about the axle, the shaft term about the shaft's own
    centre; eq. 12 then adds mL² on top. Table 3 is computed with it.
    """
    head_mass = mass - shaft_mass
    return head_mass * (head_height / 2.0 + shaft_height) ** 2 + shaft_mass * shaft_height**2 / 12.0


def com_inertia(mass, shaft_mass, head_height, shaft_height):
    """Body inertia about its own centre of mass, by parallel axes [kg·m²]."""
    head_mass = mass - shaft_mass
    centre = com_height(mass, shaft_mass, head_height, shaft_height)
    head_centre = shaft_height + head_height / 2.0
    shaft_centre = shaft_height / 2.0
    return (
        head_mass * (head_centre - centre) ** 2
        + shaft_mass * shaft_height**2 / 12.0
        + shaft_mass * (shaft_centre - centre) ** 2
    )


def body_from_head_and_shaft(mass, shaft_mass, head_height, shaft_height, convention):
    """(L, I) for the body, with I as eq. 12 expects it under ``convention``.

    :param convention: ``'paper_eq28'`` reproduces the paper (Table 3);
        ``'com'`` gives the physically consistent inertia about the COM.
    """
    centre = com_height(mass, shaft_mass, head_height, shaft_height)
    if convention == 'paper_eq28':
        return centre, paper_inertia(mass, shaft_mass, head_height, shaft_height)
    return centre, com_inertia(mass, shaft_mass, head_height, shaft_height)
