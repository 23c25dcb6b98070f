"""The paper's design, recomputed: Table 3, §4's ranks, poles, eq. 1-3, Fig. 12; or the design for a set.

Run ``design_report`` (installed) or ``python -m balbot_controller.design_report``.

With ``--parameter-set NAME|PATH`` (a shipped set, or one that
``balbot_analysis.identify`` wrote) it prints instead the design lqr_node
makes at start-up from that set with the weights it runs (the robot file's,
:func:`~balbot_controller.lqr_design.shipped_gain`): K, the open- and
closed-loop poles, and, beside them, the design from ``--against`` (default
``mr_struggles_v1_1``), so that a redesign shows what it changes. To run it,
start the nodes with ``parameter_set:=`` that file.

Table 3 sweeps the head/shaft split of the ``paper_a1`` body at a constant
m = 513.3 g. Its last row prints m2 = 500.0 g next to m1 = 0.0 g; with
m = m1 + m2 that is m2 = 513.3 g, which is also the only value that gives the
printed L = 0.0300 m and K to four decimals, so the sweep uses 513.3 g.
"""

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from balbot_controller.lqr_design import design_lqr, shipped_gain
from balbot_model import params
from balbot_model.dynamics import WheeledPendulum
from balbot_model.linearization import controllability_rank, linearize, observability_rank
from balbot_model.sizing import size_motor

TABLE3_SHAFT_MASSES_G = (0.0, 100.0, 200.0, 300.0, 400.0, 513.3)
FREE_RESPONSE_TILT = math.radians(10.0)  # §5: x(0) = [0 0.17 0 0]


@dataclass(frozen=True)
class SweepRow:
    """One row of Table 3: the split, the model and its LQR design."""

    head_mass: float  # m1 [kg]
    shaft_mass: float  # m2 [kg]
    robot: params.RobotParameters
    model: object  # balbot_model.linearization.LinearModel
    design: object  # balbot_controller.lqr_design.LqrDesign


def sweep_row(shaft_mass_g, parameter_set='paper_a1'):
    """Robot parameters, linear model and LQR design for one Table 3 row."""
    robot = params.load(parameter_set, {'body.head_shaft.shaft_mass': {'value': shaft_mass_g, 'unit': 'g'}})
    model = linearize(WheeledPendulum(robot.body))
    design = design_lqr(model, robot.controller.state_weights, robot.controller.input_weight)
    shaft_mass = shaft_mass_g * 1e-3
    return SweepRow(robot.body.mass - shaft_mass, shaft_mass, robot, model, design)


def free_response(model, design, duration=3.0, samples=601):
    """Closed-loop free response (§5, Fig. 12) from θ0 = 10°: (t, x_wheel, θ)."""
    import control

    closed = control.ss(model.A - model.B @ design.gain.reshape(1, 4), model.B, model.C, np.zeros((2, 1)))
    times = np.linspace(0.0, duration, samples)
    response = control.initial_response(closed, times, [0.0, FREE_RESPONSE_TILT, 0.0, 0.0])
    return response.time, response.outputs[0], response.outputs[1]


def format_poles(poles):
    ordered = sorted(np.asarray(poles), key=lambda p: (p.real, p.imag))
    return '  '.join(f'{p.real:9.3f}{p.imag:+8.3f}j' if abs(p.imag) > 1e-9 else f'{p.real:9.3f}' for p in ordered)


def print_report(rows, out=print):
    out('Table 3: LQR gains over the COM sweep (paper_a1, Q = I4, R = 1; paper sign, u = +Kx)')
    out(f"{'m1 [g]':>8} {'m2 [g]':>8} {'L [m]':>7}   K = [k_phi k_theta k_phidot k_thetadot]")
    for row in rows:
        k = '  '.join(f'{v:8.4f}' for v in row.design.paper_gain)
        out(f'{row.head_mass * 1e3:8.1f} {row.shaft_mass * 1e3:8.1f} {row.robot.body.com_height:7.4f}   [{k}]')
    out('')
    out('§4: controllability rank (eq. 33) and observability rank (eq. 34), y = [R*phi, theta]')
    for row in rows:
        out(f'  m1 = {row.head_mass * 1e3:5.1f} g: rank Cont = {controllability_rank(row.model)}, '
            f'rank O = {observability_rank(row.model)}')
    out('')
    out('Poles [1/s]: open loop (eig A) and closed loop (eig A - BK)')
    for row in rows:
        out(f'  m1 = {row.head_mass * 1e3:5.1f} g  open:   {format_poles(np.linalg.eigvals(row.model.A))}')
        out(f'  {"":13}closed: {format_poles(row.design.closed_loop_poles)}')
    out('')
    sizing = size_motor()
    out('§2 motor sizing (m = 0.5 kg, l = 0.08 m, theta_max = 5 deg, 400 rpm, eta = 0.8)')
    out(f'  eq. 1  t_max  = m g l sin(theta_max)  = {sizing.total_torque:.4f} N*m')
    out(f'         per motor (two motors)         = {sizing.torque_per_motor:.4f} N*m  (paper §2.2.1 misprints 0.171)')
    out(f'  eq. 2  P      = t * omega             = {sizing.power:.3f} W   (paper prints 0.759)')
    out(f'  eq. 3  P_m    = P / eta               = {sizing.motor_power:.3f} W   (paper prints 0.948)')


def plot_free_response(rows, path):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, (ax_x, ax_theta) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for row in rows:
        t, x, theta = free_response(row.model, row.design)
        label = f'm1 = {row.head_mass * 1e3:.1f} g, L = {row.robot.body.com_height:.4f} m'
        ax_x.plot(t, x, label=label)
        ax_theta.plot(t, theta, label=label)
    ax_x.set_ylabel('x = R*phi [m]')
    ax_theta.set_ylabel('theta [rad]')
    ax_theta.set_xlabel('time [s]')
    ax_x.set_title('Closed-loop free response from theta0 = 10 deg (cf. Fig. 12)')
    for axis in (ax_x, ax_theta):
        axis.grid(True)
    ax_x.legend(fontsize=8)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)


def print_set_design(robot, against, out=print):
    """The design lqr_node makes for ``robot`` (and for ``against``), with the weights it runs."""
    out(f"lqr_node's design (u = -Kx) for {robot.name}, against {against.name}")
    for which in (robot, against):
        gain, weights = shipped_gain(which)
        model = linearize(WheeledPendulum(which.body))
        closed = np.linalg.eigvals(model.A - model.B @ gain.reshape(1, 4))
        out(f'  {which.name} ({which.source})')
        out(f"    L = {which.body.com_height * 1e3:.2f} mm, I = {which.body.body_inertia * 1e7:.1f} g*cm^2, "
            f"lag {which.drive.actuator_time_constant * 1e3:.2f} ms; weights Q = {weights['state_weights']}, "
            f"R = {weights['input_weight']:g} ({weights['from']})")
        out(f"    K = [{'  '.join(f'{v:9.5f}' for v in gain)}]")
        out(f'    open:   {format_poles(np.linalg.eigvals(model.A))}')
        out(f'    closed: {format_poles(closed)}')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--figure', type=Path, default=Path('out/fig12_free_response.png'),
                        help='where to write the Fig. 12-style PNG (default: %(default)s)')
    parser.add_argument('--parameter-set', metavar='NAME|PATH',
                        help="instead of the paper's Table 3: lqr_node's design for this set")
    parser.add_argument('--against', metavar='NAME|PATH', default='mr_struggles_v1_1',
                        help='with --parameter-set: the set to compare with (default %(default)s)')
    args = parser.parse_args(argv)
    if args.parameter_set:
        try:
            print_set_design(params.load(args.parameter_set), params.load(args.against))
        except params.ParameterError as error:
            parser.exit(2, f'design_report: {error}\n')
        return
    rows = [sweep_row(m2) for m2 in TABLE3_SHAFT_MASSES_G]
    print_report(rows)
    plot_free_response(rows, args.figure)
    print(f'\nFig. 12-style free response written to {args.figure}')


if __name__ == '__main__':
    main()
