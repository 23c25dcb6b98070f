"""Region of attraction of the balance loop under the motors' limits (§6.3, §7).

Run ``region_of_attraction`` (installed) or
``python -m balbot_controller.region_of_attraction``; ``--help`` lists options.

The paper simulated its LQR (eq. 35-36, Table 3) without motor limits and
found it recovers from 10° (Fig. 12); the robot balanced only within about
±2° (§7). Here the closed loop runs on the batch simulator of
:mod:`balbot_model.batch_sim`: nonlinear model, u = −Kx sampled and held at
the control rate on the true state, the drive's cap and lag, and two geared
A-Max 16 motors clipped by battery voltage and back-EMF.

*Recovers*, precisely: starting from x(0) = [0, θ0, 0, θ̇0] the robot has not
fallen (|θ| < 90°), and over the final ``dwell`` seconds of the ``horizon``
(defaults: the last 1 s of 5 s) every control sample has |θ| ≤ 1° **and** the
drive delivers the commanded torque (neither cap nor motor clip active). The
second half rules out the bang-bang limit cycle: a loop that keeps its torque
pinned at the limits may hover near upright, but it is not regulating and is
counted as *unsettled*, with its residual amplitude reported.

*Recovery angle*: for tilts θ̇0 = 0, the largest tested θ0 such that every
tested tilt at or below it recovers, with the next tested tilt above it
failing; the gap is at most ``tolerance``. It is found by bisection
generalised to several points per round (multisection), vectorised over
controllers and supply voltages. The loop is odd-symmetric (x → −x), so only
positive tilts are searched.

Sweeps: Table 3's COM rows (paper_a1), battery voltage, control rate and
delay, and a search over LQR weights (python-control via
:func:`~balbot_controller.lqr_design.design_lqr`) for the K with the largest
recovery angle within the motor limits.
"""

import argparse
import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm
from scipy.stats import qmc

from balbot_controller.design_report import TABLE3_SHAFT_MASSES_G, sweep_row
from balbot_controller.lqr_design import WeightError, design_lqr
from balbot_model import params
from balbot_model.batch_sim import BatchSimulator
from balbot_model.dynamics import THETA, THETA_DOT, WheeledPendulum
from balbot_model.linearization import linearize

RECOVERED, UNSETTLED, FELL = 0, 1, 2
OUTCOME_NAMES = ('recovered', 'unsettled', 'fell')
TABLE3_FIRST_ROW_GAIN = (-1.0, -57.4808, 0.1385, -7.7517)  # Table 3, m1 = 513.3 g, as u = −Kx
DEFAULT_VOLTAGES = (4.5, 6.0, 7.4, 9.0, 12.0, 13.5)  # V; the Qik 2s9v1 accepts 4.5-13.5 V
DEFAULT_RATES = (100.0, 200.0, 500.0, 1000.0)  # Hz
DEFAULT_DELAYS = (0, 1, 2)  # control samples
WEIGHT_BOX = (-6.0, 2.0)  # log10 of each Q diagonal entry, with R = 1
DEFAULT_MAX_TILT = math.radians(45.0)
DEFAULT_TOLERANCE = math.radians(0.05)


@dataclass(frozen=True)
class RecoveryCriterion:
    """What counts as recovered (module docstring).

    :param band: |θ| that counts as upright [rad] (1°).
    :param horizon: simulated time [s].
    :param dwell: final stretch of the horizon that must be upright and unsaturated [s].
    """

    band: float = math.radians(1.0)
    horizon: float = 5.0
    dwell: float = 1.0

    def __post_init__(self):
        if not 0.0 < self.dwell < self.horizon:
            raise ValueError(f'need 0 < dwell < horizon, got dwell={self.dwell} s, horizon={self.horizon} s')
        if not 0.0 < self.band < math.pi / 2:
            raise ValueError(f'band must be in (0, pi/2) rad, got {self.band}')

    def judge(self, result):
        """(outcome codes, residual amplitude max|θ| over the dwell [rad]) per robot."""
        final = result.times >= result.times[-1] - self.dwell - 1e-12
        tilt = np.abs(result.tilts[final])
        amplitude = tilt.max(axis=0)
        upright = amplitude <= self.band
        regulating = ~result.saturated[final[1:]].any(axis=0)
        codes = np.full(tilt.shape[1], UNSETTLED)
        codes[upright & regulating] = RECOVERED
        codes[result.fallen] = FELL
        return codes, amplitude


@dataclass(frozen=True)
class RecoveryAngles:
    """Result of :func:`recovery_angles`, one entry per controller [rad].

    :param angle: largest tested tilt with every tested tilt up to it recovering.
    :param first_failure: the tested tilt just above it that did not recover
        (``max_tilt`` itself recovered if this is NaN).
    """

    angle: np.ndarray
    first_failure: np.ndarray


def tilt_starts(tilts, rates=None):
    """Initial states [0, θ0, 0, θ̇0], shape (N, 4)."""
    tilts = np.asarray(tilts, dtype=float).ravel()
    starts = np.zeros((tilts.size, 4))
    starts[:, THETA] = tilts
    if rates is not None:
        starts[:, THETA_DOT] = np.asarray(rates, dtype=float).ravel()
    return starts


def recovers(simulator, gains, tilts, criterion, battery_voltage=None):
    """Outcome codes for start tilts ``tilts`` (θ̇0 = 0), one simulation each."""
    result = simulator.run(tilt_starts(tilts), gains, criterion.horizon, battery_voltage)
    return criterion.judge(result)[0]


def recovery_angles(
    simulator,
    gains,
    criterion,
    battery_voltage=None,
    max_tilt=DEFAULT_MAX_TILT,
    tolerance=DEFAULT_TOLERANCE,
    points_per_round=7,
    accept=RECOVERED,
):
    """Recovery angle of each controller (module docstring), by vectorised multisection.

    Round 1 tests ``points_per_round`` tilts evenly up to ``max_tilt``; each
    later round tests as many evenly inside the bracket [last recovered, first
    failed], until it is narrower than ``tolerance``. With one point per round
    this is plain bisection.

    :param gains: K for u = −Kx, shape (C, 4) or (4,).
    :param battery_voltage: supply [V], scalar or shape (C,).
    :param max_tilt: largest tilt tried [rad].
    :param tolerance: bracket width at which to stop [rad].
    :param points_per_round: tilts per controller per round [-].
    :param accept: worst outcome that still counts; ``UNSETTLED`` gives the
        largest tilt from which the robot does not fall.
    """
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    count = gains.shape[0]
    voltage = None if battery_voltage is None else np.broadcast_to(np.asarray(battery_voltage, float), (count,))
    low = np.zeros(count)
    high = np.full(count, max_tilt)
    high_tested = np.zeros(count, dtype=bool)
    fractions = np.arange(1, points_per_round + 1) / points_per_round
    while True:
        tilts = low[:, None] + (high - low)[:, None] * fractions[None, :]
        per_robot = np.repeat(np.arange(count), points_per_round)
        codes = recovers(
            simulator,
            gains[per_robot],
            tilts.ravel(),
            criterion,
            None if voltage is None else voltage[per_robot],
        ).reshape(count, points_per_round)
        failed = codes > accept
        any_failed = failed.any(axis=1)
        first = np.where(any_failed, failed.argmax(axis=1), points_per_round)
        rows = np.arange(count)
        padded = np.concatenate([low[:, None], tilts], axis=1)
        new_low = padded[rows, first]
        new_high = np.where(any_failed, tilts[rows, np.minimum(first, points_per_round - 1)], high)
        high_tested |= any_failed
        low, high = new_low, new_high
        if np.all(high - low <= tolerance):
            break
        fractions = np.arange(1, points_per_round + 1) / (points_per_round + 1)
    return RecoveryAngles(angle=low, first_failure=np.where(high_tested, high, np.nan))


def recovery_map(simulator, gain, tilts, rates, criterion, battery_voltage=None):
    """Outcome codes and residual amplitude over a tilt × tilt-rate grid, shape (rates, tilts)."""
    tilt_grid, rate_grid = np.meshgrid(tilts, rates)
    result = simulator.run(tilt_starts(tilt_grid, rate_grid), gain, criterion.horizon, battery_voltage)
    codes, amplitude = criterion.judge(result)
    return codes.reshape(tilt_grid.shape), amplitude.reshape(tilt_grid.shape)


def sampled_loop_radius(model, gain, control_period, lag_time_constant=0.0, delay_samples=0):
    """Spectral radius of the linearised sampled-data loop (< 1: stable upright).

    The plant of eq. 31 with the actuator lag, discretised exactly for a held
    input (zero-order hold), closed with u_k = −K x_{k−n}. Above 1, every
    start but the exact origin leaves the linear regime and ends in a fall or
    in a limit cycle at the torque limits.

    :param model: :class:`~balbot_model.linearization.LinearModel`.
    :param gain: K for u = −Kx, shape (4,).
    :param control_period: T_c [s].
    :param lag_time_constant: first-order actuator lag [s]; 0 for none.
    :param delay_samples: n [-].
    """
    gain = np.asarray(gain, dtype=float).reshape(4)
    if lag_time_constant > 0.0:
        a = np.zeros((5, 5))
        a[:4, :4], a[:4, 4:] = model.A, model.B
        a[4, 4] = -1.0 / lag_time_constant
        b = np.zeros((5, 1))
        b[4, 0] = 1.0 / lag_time_constant
        k = np.append(gain, 0.0)
    else:
        a, b, k = model.A, model.B, gain
    n = a.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n:] = a, b
    discrete = expm(block * control_period)
    ad, bd = discrete[:n, :n], discrete[:n, n:]
    if delay_samples == 0:
        return float(np.max(np.abs(np.linalg.eigvals(ad - bd @ k[None, :]))))
    # State [z, u_{k-n}, ..., u_{k-1}]: the oldest queued command is applied.
    size = n + delay_samples
    loop = np.zeros((size, size))
    loop[:n, :n], loop[:n, n] = ad, bd[:, 0]
    for i in range(delay_samples - 1):
        loop[n + i, n + i + 1] = 1.0
    loop[size - 1, :n] = -k
    return float(np.max(np.abs(np.linalg.eigvals(loop))))


@dataclass
class Setting:
    """One simulator configuration and the search resolution used with it."""

    robot: object
    criterion: RecoveryCriterion
    control_period: float
    delay_samples: int = 0
    motor_limits: bool = True
    actuator_lag: bool = True
    physics_step: float = 1e-3
    max_tilt: float = DEFAULT_MAX_TILT
    tolerance: float = DEFAULT_TOLERANCE
    points_per_round: int = 7

    def simulator(self, control_period=None, delay_samples=None):
        """A :class:`BatchSimulator` for this setting, optionally at another rate or delay."""
        return BatchSimulator(
            self.robot,
            control_period=control_period or self.control_period,
            physics_step=self.physics_step,
            delay_samples=self.delay_samples if delay_samples is None else delay_samples,
            motor_limits=self.motor_limits,
            actuator_lag=self.actuator_lag,
        )

    def angles(self, simulator, gains, battery_voltage=None):
        """Recovery angles [rad] of ``gains`` at this setting's search resolution."""
        return recovery_angles(
            simulator, gains, self.criterion, battery_voltage, self.max_tilt, self.tolerance, self.points_per_round
        ).angle

    @property
    def lag(self):
        """Actuator lag in effect [s]."""
        return self.robot.drive.actuator_time_constant if self.actuator_lag else 0.0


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


def angle_rows(setting, simulator, model, controllers, battery_voltage=None, **labels):
    """Recovery and no-fall angles of each controller under one setting, as table rows."""
    gains = np.array([c.gain for c in controllers])
    search = (setting.max_tilt, setting.tolerance, setting.points_per_round)
    strict = recovery_angles(simulator, gains, setting.criterion, battery_voltage, *search)
    no_fall = recovery_angles(simulator, gains, setting.criterion, battery_voltage, *search, accept=UNSETTLED)
    rows = []
    for i, controller in enumerate(controllers):
        radius = sampled_loop_radius(model, controller.gain, simulator.control_period,
                                     simulator.lag_time_constant, simulator.delay_samples)
        rows.append({**labels, 'controller': controller.name, 'recovery_deg': math.degrees(strict.angle[i]),
                     'no_fall_deg': math.degrees(no_fall.angle[i]), 'sampled_loop_radius': radius,
                     'reached_max_tilt': bool(np.isnan(strict.first_failure[i])),
                     'gain_text': '[' + ', '.join(f'{k:.4g}' for k in controller.gain) + ']'})
    return rows


def com_sweep(setting, search_candidates, log=print):
    """Table 3's rows (paper_a1): Table 3's own K and the best K found for each row."""
    rows = []
    for shaft_mass_g in TABLE3_SHAFT_MASSES_G:
        row = sweep_row(shaft_mass_g)
        row_setting = Setting(**{**setting.__dict__, 'robot': row.robot})
        best, _ = weight_search(row_setting, row.model, candidates=search_candidates, refinements=1,
                                log=lambda _text: None)
        table3 = Controller('Table 3 K of this row', row.design.gain, 'Table 3')
        controllers = [table3] + ([best] if best else [])
        labels = {'head_mass_g': row.head_mass * 1e3, 'com_height_m': row.robot.body.com_height}
        found = angle_rows(row_setting, row_setting.simulator(), row.model, controllers, **labels)
        log(f'  COM L = {row.robot.body.com_height:.4f} m: ' +
            ', '.join(f"{r['controller']} {r['recovery_deg']:.2f} deg" for r in found))
        rows += found
    return rows


def voltage_sweep(setting, model, controllers, voltages=DEFAULT_VOLTAGES):
    """Recovery angles over battery voltage, all voltages in one batch per search."""
    simulator = setting.simulator()
    grid = [(v, c) for v in voltages for c in controllers]
    rows = angle_rows(setting, simulator, model, [c for _v, c in grid], np.array([v for v, _c in grid]))
    for row, (voltage, _controller) in zip(rows, grid, strict=True):
        row['battery_voltage_v'] = voltage
    return rows


def timing_sweep(setting, model, controllers, rates=DEFAULT_RATES, delays=DEFAULT_DELAYS):
    """Recovery angles over control rate and delay (in control samples)."""
    rows = []
    for rate in rates:
        for delay in delays:
            simulator = setting.simulator(control_period=1.0 / rate, delay_samples=delay)
            rows += angle_rows(setting, simulator, model, controllers, control_rate_hz=rate, delay_samples=delay,
                               delay_s=delay / rate)
    return rows


def plot_maps(maps, tilts, rates, path):
    """One panel per controller: outcome over tilt × tilt rate."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    colours = ('#2a9d8f', '#e9c46a', '#e76f51')
    figure, axes = plt.subplots(1, len(maps), figsize=(5.5 * len(maps), 4.5), squeeze=False)
    for axis, (title, codes) in zip(axes[0], maps.items(), strict=True):
        axis.pcolormesh(np.degrees(tilts), np.degrees(rates), codes, cmap=ListedColormap(colours), vmin=-0.5,
                        vmax=2.5, shading='nearest')
        axis.set_title(title, fontsize=9)
        axis.set_xlabel('initial tilt theta0 [deg]')
        axis.set_ylabel('initial tilt rate [deg/s]')
    axes[0][0].legend(handles=[Patch(color=c, label=n) for c, n in zip(colours, OUTCOME_NAMES, strict=True)],
                      loc='upper right', fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_sweeps(com_rows, voltage_rows, timing_rows, path):
    """Recovery angle against COM height, battery voltage and control rate/delay."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, (ax_com, ax_volt, ax_rate) = plt.subplots(1, 3, figsize=(15, 4.2))
    for name in dict.fromkeys(r['controller'] for r in com_rows):
        rows = [r for r in com_rows if r['controller'] == name]
        ax_com.plot([r['com_height_m'] * 1e3 for r in rows], [r['recovery_deg'] for r in rows], 'o-', label=name)
        ax_com.plot([r['com_height_m'] * 1e3 for r in rows], [r['no_fall_deg'] for r in rows], 'x:', alpha=0.6,
                    label=f'{name}: does not fall')
    ax_com.set_xlabel('COM height L [mm] (Table 3 rows, paper_a1)')
    for name in dict.fromkeys(r['controller'] for r in voltage_rows):
        rows = [r for r in voltage_rows if r['controller'] == name]
        ax_volt.plot([r['battery_voltage_v'] for r in rows], [r['recovery_deg'] for r in rows], 'o-', label=name)
        ax_volt.plot([r['battery_voltage_v'] for r in rows], [r['no_fall_deg'] for r in rows], 'x:', alpha=0.6,
                     label=f'{name}: does not fall')
    ax_volt.set_xlabel('battery voltage [V]')
    for name in dict.fromkeys(r['controller'] for r in timing_rows):
        for delay in sorted({r['delay_samples'] for r in timing_rows}):
            rows = [r for r in timing_rows if r['controller'] == name and r['delay_samples'] == delay]
            ax_rate.plot([r['control_rate_hz'] for r in rows], [r['recovery_deg'] for r in rows], 'o-',
                         label=f'{name}, delay {delay}')
    ax_rate.set_xscale('log')
    ax_rate.set_xlabel('control rate [Hz]')
    for axis in (ax_com, ax_volt, ax_rate):
        axis.set_ylabel('recovery angle [deg]')
        axis.grid(True)
        if axis.lines:
            axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def write_csv(rows, path):
    if not rows:
        return
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with path.open('w', newline='') as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


def markdown_table(rows, columns):
    """``columns``: (header, key, format) triples."""
    lines = ['| ' + ' | '.join(h for h, _k, _f in columns) + ' |', '|' + ' --- |' * len(columns)]
    for row in rows:
        lines.append('| ' + ' | '.join(format(row[k], f) if k in row else '' for _h, k, f in columns) + ' |')
    return '\n'.join(lines)


ANGLE_COLUMNS = [('controller', 'controller', ''), ('recovery [deg]', 'recovery_deg', '.2f'),
                 ('does not fall [deg]', 'no_fall_deg', '.2f'), ('sampled-loop radius', 'sampled_loop_radius', '.3f')]


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--parameter-set', default='mr_struggles_v1_1', help='shipped set or YAML path')
    parser.add_argument('--gain', type=float, nargs=4, metavar=('K_PHI', 'K_THETA', 'K_PHIDOT', 'K_THETADOT'),
                        help='an extra controller K for u = -Kx')
    parser.add_argument('--weights', type=float, nargs=5, metavar=('Q_PHI', 'Q_THETA', 'Q_PHIDOT', 'Q_THETADOT', 'R'),
                        help='an extra controller designed by LQR with these weights')
    parser.add_argument('--battery-voltage', type=float, help='override drive.battery_voltage [V]')
    parser.add_argument('--control-rate', type=float, help='control rate [Hz] (default: the set\'s control_period)')
    parser.add_argument('--delay-samples', type=int, default=0, help='delay in control samples (default 0)')
    parser.add_argument('--no-motor-limits', action='store_true', help='remove torque cap and motor clip')
    parser.add_argument('--no-actuator-lag', action='store_true', help='remove the first-order actuator lag')
    parser.add_argument('--horizon', type=float, default=5.0, help='simulated time [s] (default 5)')
    parser.add_argument('--dwell', type=float, default=1.0, help='final time that must be settled [s] (default 1)')
    parser.add_argument('--band', type=float, default=1.0, help='upright band [deg] (default 1)')
    parser.add_argument('--physics-step', type=float, default=1e-3, help='largest RK4 step [s] (default 1e-3)')
    parser.add_argument('--tolerance', type=float, default=0.05, help='recovery-angle resolution [deg]')
    parser.add_argument('--max-tilt', type=float, default=45.0, help='largest tilt searched [deg]')
    parser.add_argument('--search-candidates', type=int, default=128,
                        help='first-stage LQR weight candidates; 0 skips the search (default 128)')
    parser.add_argument('--map-size', type=int, nargs=2, default=(40, 25), metavar=('TILTS', 'RATES'),
                        help='tilt x rate grid of the 2-D map (default 40 25: 1000 points)')
    parser.add_argument('--map-range', type=float, nargs=2, default=(30.0, 200.0), metavar=('DEG', 'DEG_PER_S'),
                        help='map half-ranges of tilt [deg] and tilt rate [deg/s]')
    parser.add_argument('--sweeps', default='com,voltage,timing',
                        help="comma list of com, voltage, timing, or 'none' (default all)")
    parser.add_argument('--out', type=Path, default=Path('out/region_of_attraction'), help='output folder')
    args = parser.parse_args(argv)
    for name in ('horizon', 'dwell', 'band', 'physics_step', 'tolerance', 'max_tilt'):
        if not getattr(args, name) > 0:
            parser.error(f'--{name.replace("_", "-")} must be > 0')
    if args.delay_samples < 0 or args.search_candidates < 0:
        parser.error('--delay-samples and --search-candidates must be >= 0')
    args.sweeps = set() if args.sweeps == 'none' else set(args.sweeps.split(','))
    if not args.sweeps <= {'com', 'voltage', 'timing'}:
        parser.error(f'unknown sweeps: {sorted(args.sweeps - {"com", "voltage", "timing"})}')
    return args


def setting_from_args(args):
    """(robot, linear model, :class:`Setting`) for the command-line options."""
    overrides = {}
    if args.battery_voltage is not None:
        overrides['drive.battery_voltage'] = {'value': args.battery_voltage, 'unit': 'V'}
    robot = params.load(args.parameter_set, overrides)
    model = linearize(WheeledPendulum(robot.body))
    criterion = RecoveryCriterion(band=math.radians(args.band), horizon=args.horizon, dwell=args.dwell)
    period = 1.0 / args.control_rate if args.control_rate else robot.controller.control_period
    setting = Setting(robot, criterion, period, args.delay_samples, not args.no_motor_limits,
                      not args.no_actuator_lag, args.physics_step, math.radians(args.max_tilt),
                      math.radians(args.tolerance))
    return robot, model, setting


def given_controllers(args, model):
    """Controllers from --gain and --weights."""
    given = []
    if args.gain:
        given.append(Controller('given K', np.array(args.gain), '--gain'))
    if args.weights:
        design = design_lqr(model, args.weights[:4], args.weights[4])
        given.append(Controller('given weights', design.gain, '--weights', tuple(args.weights)))
    return given


def map_outcomes(simulator, controllers, tilts, rates, criterion):
    """Outcome grid per controller (for :func:`plot_maps`) and the share of each outcome."""
    maps, fractions = {}, {}
    for controller in controllers:
        started = time.perf_counter()
        codes, _amplitude = recovery_map(simulator, controller.gain, tilts, rates, criterion)
        maps[f'{controller.name}\n{controller.origin}'] = codes
        fractions[controller.name] = {n: float(np.mean(codes == code)) for code, n in enumerate(OUTCOME_NAMES)}
        fractions[controller.name]['seconds'] = time.perf_counter() - started
    return maps, fractions


def markdown_report(summary, args):
    """summary.md: the side-by-side table and one table per sweep."""
    s = summary
    report = [f"# Region of attraction: {s['parameter_set']}", '',
              f"{s['control_rate_hz']:.0f} Hz sample-and-hold, delay {s['delay_samples']} samples, "
              f"{s['battery_voltage_v']:.1f} V, motor limits {'on' if s['motor_limits'] else 'off'}, "
              f"actuator lag {s['actuator_lag_s'] * 1e3:.1f} ms. Recovered: |theta| <= {args.band} deg and "
              f'unsaturated over the last {args.dwell} s of {args.horizon} s.', '',
              markdown_table(s['side_by_side'], [*ANGLE_COLUMNS, ('K (u = -Kx)', 'gain_text', ''),
                                                 ('from', 'origin', '')]),
              '', f'A recovery angle equal to --max-tilt ({args.max_tilt} deg) means at least that much.']
    sections = (
        ('com_sweep', 'COM sweep (Table 3 rows, paper_a1)',
         [('m1 [g]', 'head_mass_g', '.1f'), ('L [m]', 'com_height_m', '.4f')]),
        ('voltage_sweep', 'Battery voltage', [('V', 'battery_voltage_v', '.1f')]),
        ('timing_sweep', 'Control rate and delay',
         [('rate [Hz]', 'control_rate_hz', '.0f'), ('delay [samples]', 'delay_samples', 'd')]),
    )
    for key, title, columns in sections:
        if s[key]:
            report += ['', f'## {title}', '', markdown_table(s[key], [*columns, *ANGLE_COLUMNS])]
    return '\n'.join(report) + '\n'


def main(argv=None):
    args = parse_args(argv)
    started = time.perf_counter()
    robot, model, setting = setting_from_args(args)
    print(f'{robot.name}: {1.0 / setting.control_period:.0f} Hz, delay {setting.delay_samples}, '
          f'{robot.drive.battery_voltage:.1f} V, motor limits {"on" if setting.motor_limits else "off"}, '
          f'lag {setting.lag * 1e3:.1f} ms')
    best, search_rows = None, []
    if args.search_candidates > 0:
        print('LQR weight search (Q = diag(10^a), R = 1):')
        best, search_rows = weight_search(setting, model, candidates=args.search_candidates)
    controllers = controllers_for(robot, model, given_controllers(args, model) + ([best] if best else []))
    simulator = setting.simulator()
    side_by_side = angle_rows(setting, simulator, model, controllers)
    for row, controller in zip(side_by_side, controllers, strict=True):
        row['gain'] = controller.gain.tolist()
        row['origin'] = controller.origin

    args.out.mkdir(parents=True, exist_ok=True)
    tilts = np.radians(np.linspace(-args.map_range[0], args.map_range[0], args.map_size[0]))
    rates = np.radians(np.linspace(-args.map_range[1], args.map_range[1], args.map_size[1]))
    maps, map_fractions = map_outcomes(simulator, controllers, tilts, rates, setting.criterion)
    plot_maps(maps, tilts, rates, args.out / 'map.png')

    sweep_controllers = [controllers[0]] + ([best] if best else [])
    com_rows = com_sweep(setting, max(16, args.search_candidates // 4)) if 'com' in args.sweeps else []
    voltage_rows = voltage_sweep(setting, model, sweep_controllers) if 'voltage' in args.sweeps else []
    timing_rows = timing_sweep(setting, model, sweep_controllers) if 'timing' in args.sweeps else []
    if args.sweeps:
        plot_sweeps(com_rows, voltage_rows, timing_rows, args.out / 'sweeps.png')
    for name, rows in (('side_by_side', side_by_side), ('com_sweep', com_rows), ('voltage_sweep', voltage_rows),
                       ('timing_sweep', timing_rows), ('weight_search', search_rows)):
        write_csv(rows, args.out / f'{name}.csv')

    summary = {
        'parameter_set': robot.name, 'control_rate_hz': 1.0 / setting.control_period,
        'delay_samples': setting.delay_samples, 'battery_voltage_v': robot.drive.battery_voltage,
        'motor_limits': setting.motor_limits, 'actuator_lag_s': setting.lag, 'physics_step_s': simulator.physics_step,
        'criterion': {'band_deg': args.band, 'horizon_s': args.horizon, 'dwell_s': args.dwell,
                      'tolerance_deg': args.tolerance},
        'side_by_side': side_by_side,
        'map': {'tilt_deg': np.degrees(tilts).tolist(), 'rate_deg_s': np.degrees(rates).tolist(),
                'fractions': map_fractions},
        'com_sweep': com_rows, 'voltage_sweep': voltage_rows, 'timing_sweep': timing_rows,
        'seconds': time.perf_counter() - started,
    }
    (args.out / 'summary.json').write_text(json.dumps(summary, indent=1))
    report = markdown_report(summary, args)
    (args.out / 'summary.md').write_text(report)
    print(report)
    print(f'written to {args.out}/ (summary.md, summary.json, *.csv, map.png'
          f'{", sweeps.png" if args.sweeps else ""}) in {summary["seconds"]:.0f} s')


if __name__ == '__main__':
    main()
