"""Controllers to compare: the paper's gains, and an LQR weight search for the largest recovery angle.

The search designs with python-control via
:func:`~balbot_controller.lqr_design.design_lqr` and scores each K by its
recovery angle (:mod:`balbot_controller.recovery`) within the motor limits.
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from balbot_controller.lqr_design import WeightError, design_lqr
from balbot_controller.sampled_loop import sampled_loop_radius

TABLE3_FIRST_ROW_GAIN = (-1.0, -57.4808, 0.1385, -7.7517)  # Table 3, m1 = 513.3 g, as u = −Kx
WEIGHT_BOX = (-6.0, 2.0)  # log10 of each Q diagonal entry, with R = 1


@dataclass
class Controller:
    """A named gain, and where it came from."""

    name: str
    gain: np.ndarray
    origin: str
    weights: tuple = None  # (q_phi, q_theta, q_phidot, q_thetadot, r) when designed by LQR


def weight_search(setting, model, candidates=128, refinements=2, seed=0, log=print):
    """Q = diag(10^a), R = 1: Sobol search over a, then refinement around the best.

    Scaling Q and R together leaves K unchanged, so R is fixed at 1. Designs
    whose linearised sampled loop is unstable (:func:`sampled_loop_radius` ≥ 1)
    cannot settle and score 0 without simulation.

    :returns: (best :class:`Controller`, list of row dicts for every candidate).
    """
    low, high = WEIGHT_BOX
    centre, half_width = np.full(4, (low + high) / 2), np.full(4, (high - low) / 2)
    rows, best = [], None
    simulator = setting.simulator()
    for stage in range(refinements + 1):
        sampler = qmc.Sobol(d=4, scramble=True, seed=seed + stage)
        unit = sampler.random(candidates if stage == 0 else candidates // 2)
        exponents = np.clip(centre + (2 * unit - 1) * half_width, low, high)
        if stage == 0:
            exponents = np.vstack([np.zeros(4), exponents])  # eq. 35-36 itself
        designs = []
        for a in exponents:
            try:
                design = design_lqr(model, 10.0**a, 1.0)
            except WeightError:
                continue
            radius = sampled_loop_radius(model, design.gain, setting.control_period, setting.lag, setting.delay_samples)
            designs.append((a, design.gain, radius))
        angles = np.zeros(len(designs))
        stable = [i for i, (_a, _gain, radius) in enumerate(designs) if radius < 1.0]
        if stable:
            angles[stable] = setting.angles(simulator, np.array([designs[i][1] for i in stable]))
        for (a, gain, radius), angle in zip(designs, angles, strict=True):
            rows.append({'stage': stage, 'log10_q': a.tolist(), 'gain': gain.tolist(), 'radius': radius,
                         'recovery_deg': math.degrees(angle)})
        best = _pick_best(best, designs, angles, setting.tolerance)
        log(f'  weight search stage {stage}: {len(designs)} designs, {len(stable)} with a stable sampled loop, '
            f'chosen so far {math.degrees(best[2]) if best else 0.0:.2f} deg')
        if best is None:
            break
        centre, half_width = best[0], half_width / 4.0
    if best is None:
        return None, rows
    q = tuple(float(v) for v in 10.0 ** best[0])
    name = 'best K (weight search)'
    origin = 'Q = diag(' + ', '.join(f'{v:.3g}' for v in q) + '), R = 1'
    return Controller(name, np.asarray(best[1]), origin, (*q, 1.0)), rows


def _pick_best(best, designs, angles, tolerance):
    """Largest recovery angle; among those within ``tolerance`` of it, the smallest sampled-loop radius.

    Many gains reach the same angle (the motors' limit, not K's); the most
    damped sampled loop among them has the most margin for delay and rate.
    """
    pool = [] if best is None else [best]
    pool += [(a, gain, float(angle), radius) for (a, gain, radius), angle in zip(designs, angles, strict=True)
             if radius < 1.0]
    if not pool:
        return None
    top = max(entry[2] for entry in pool)
    return min((entry for entry in pool if entry[2] >= top - tolerance), key=lambda entry: entry[3])


def controllers_for(robot, model, extra=()):
    """The paper's two gains for this model: eq. 35-36 redesigned on it, and Table 3 as printed."""
    weights = (*robot.controller.state_weights, robot.controller.input_weight)
    eq35 = design_lqr(model, robot.controller.state_weights, robot.controller.input_weight)
    return [
        Controller('paper design (eq. 35-36 on this model)', eq35.gain, f'LQR Q = diag{weights[:4]}, R = {weights[4]}',
                   weights),
        Controller('paper K (Table 3, m1 = 513.3 g)', np.array(TABLE3_FIRST_ROW_GAIN), 'Table 3 as printed'),
        *extra,
    ]
