"""Region of attraction of the balance loop under the motors' limits (§6.3, §7).

Run ``region_of_attraction`` (installed) or
``python -m balbot_controller.region_of_attraction``; ``--help`` lists options.

The paper simulated its LQR (eq. 35-36, Table 3) without motor limits and
found it recovers from 10° (Fig. 12); the robot balanced only within about
±2° (§7). This command puts the motors' limits back: recovery angles and an
outcome map over tilt × tilt rate (:mod:`balbot_controller.recovery`) for the
paper's gains and the best K of an LQR weight search
(:mod:`balbot_controller.weight_search`), then sweeps
(:mod:`balbot_controller.roa_sweeps`) over Table 3's COM rows (paper_a1),
battery voltage, control rate and delay. Tables go to CSV, JSON and Markdown,
figures (:mod:`balbot_controller.roa_plots`) to PNG.

``--controller lqr|mpc`` evaluates only the controller the robot runs instead: lqr_node's K (the robot
file's weights), or mpc_node's plan within the battery (:mod:`balbot_controller.mpc`, the same weights),
on the same simulator, criterion and search, and prints its recovery and does-not-fall angles
(``--json``: ``{"recovery_deg": ..., "does_not_fall_deg": ...}``). ``--lag-on voltage`` runs it on the
physical limit's model instead (the lag on the terminal voltage:
:class:`balbot_controller.physical_limit.LoopSimulator`), where docs/paper.md compares it with the limit.
"""

import argparse
import csv
import json
import math
import time
from pathlib import Path

import numpy as np

from balbot_controller.lqr_design import design_lqr, shipped_gain
from balbot_controller.mpc import MpcPolicy, VoltageMpc
from balbot_controller.physical_limit import LoopSimulator
from balbot_controller.recovery import (
    OUTCOME_NAMES,
    UNSETTLED,
    RecoveryCriterion,
    Setting,
    recovery_angles,
    recovery_map,
)
from balbot_controller.roa_plots import plot_maps, plot_sweeps
from balbot_controller.roa_sweeps import angle_rows, com_sweep, timing_sweep, voltage_sweep
from balbot_controller.weight_search import Controller, controllers_for, weight_search
from balbot_model import params
from balbot_model.dynamics import WheeledPendulum
from balbot_model.linearization import linearize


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
    parser.add_argument('--controller', choices=('lqr', 'mpc'),
                        help="only the robot's controller: lqr_node's K or mpc_node's plan (no report, no files)")
    parser.add_argument('--lag-on', choices=('torque', 'voltage'), default='torque',
                        help='with --controller: the lag on the torque command (batch_sim, default) or on the '
                             'terminal voltage (the physical limit\'s model)')
    parser.add_argument('--json', action='store_true', help='with --controller: print the angles as JSON')
    args = parser.parse_args(argv)
    if (args.json or args.lag_on != 'torque') and not args.controller:
        parser.error('--json and --lag-on go with --controller')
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


def controller_angles(args, robot, setting):
    """{'recovery_deg', 'does_not_fall_deg'} of the robot's controller ``args.controller`` (module docstring)."""
    gain, weights = shipped_gain(robot)
    if args.controller == 'mpc':
        law = MpcPolicy(VoltageMpc(robot, state_weights=weights['state_weights'],
                                   input_weight=weights['input_weight'], period=setting.control_period))
    else:
        law = gain
    if args.lag_on == 'voltage':
        simulator = LoopSimulator(robot, 'voltage', setting.physics_step, setting.control_period)
    else:
        simulator = setting.simulator()
    search = (setting.criterion, None, setting.max_tilt, setting.tolerance, setting.points_per_round)
    recovered = recovery_angles(simulator, law, *search).angle[0]
    upright = recovery_angles(simulator, law, *search, accept=UNSETTLED).angle[0]
    return {'controller': args.controller, 'lag_on': args.lag_on, 'battery_voltage_v': robot.drive.battery_voltage,
            'recovery_deg': math.degrees(recovered), 'does_not_fall_deg': math.degrees(upright)}


def main(argv=None):
    args = parse_args(argv)
    started = time.perf_counter()
    robot, model, setting = setting_from_args(args)
    if args.controller:
        angles = controller_angles(args, robot, setting)
        print(json.dumps(angles) if args.json else
              f"{robot.name}, {args.controller} ({args.lag_on} lag), {angles['battery_voltage_v']:g} V: recovers "
              f"from {angles['recovery_deg']:.2f} deg, does not fall from {angles['does_not_fall_deg']:.2f} deg")
        return angles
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
