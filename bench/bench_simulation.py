"""Simulation speed of the batch closed-loop simulator against scipy (issue 6, part 2).

    ./balbot run python bench/bench_simulation.py [--out bench/results/simulation.json]

Measures, in one run on this machine:

* one trajectory: simulated seconds per wall second, batch simulator (N = 1)
  and the scipy reference (``solve_ivp`` DOP853 between control samples);
* a batch of 1000 trajectories: the batch simulator, and the scipy
  per-trajectory loop timed on ``--reference-count`` of them and scaled
  linearly to 1000 (a loop of independent solves is linear in N);
* a 1000-point region-of-attraction map (40 tilts × 25 tilt rates), the
  issue's goal being under 10 s on a 2-core machine;
* one recovery angle (multisection to 0.05°).

Every run is the robot as built (``mr_struggles_v1_1``), 200 Hz sample-and-hold,
motor limits and lag on, 1 ms RK4, 5 s horizon. Ratios are against the scipy
baseline measured in the same run. Results go to JSON.
"""

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from balbot_controller import recovery
from balbot_controller.lqr_design import design_lqr
from balbot_model import params
from balbot_model.batch_sim import BatchSimulator, solve_ivp_reference
from balbot_model.dynamics import WheeledPendulum
from balbot_model.linearization import linearize

HORIZON = 5.0  # s
BATCH = 1000
MAP_SHAPE = (40, 25)  # tilts × rates = 1000 points
SETTLING_WEIGHTS = ((2e-5, 1.5e-3, 3.7e-5, 1.76e-2), 1.0)  # a weight-search result that settles at 200 Hz


def timed(function, *args, **kwargs):
    started = time.perf_counter()
    value = function(*args, **kwargs)
    return value, time.perf_counter() - started


def batch_starts(count, seed=0):
    """Tilts within ±25° and tilt rates within ±100°/s, reproducible."""
    rng = np.random.default_rng(seed)
    return recovery.tilt_starts(np.radians(rng.uniform(-25, 25, count)), np.radians(rng.uniform(-100, 100, count)))


def machine():
    model = 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {'cpu': model, 'cores': os.cpu_count(), 'python': platform.python_version(), 'numpy': np.__version__,
            'platform': platform.platform()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'simulation.json')
    parser.add_argument('--reference-count', type=int, default=20,
                        help='trajectories the scipy loop is timed on (default 20)')
    args = parser.parse_args(argv)
    robot = params.load('mr_struggles_v1_1')
    model = linearize(WheeledPendulum(robot.body))
    gain = design_lqr(model, *SETTLING_WEIGHTS).gain
    simulator = BatchSimulator(robot)
    starts = batch_starts(BATCH)

    single, single_s = timed(simulator.run, starts[:1], gain, HORIZON)
    _, reference_single_s = timed(solve_ivp_reference, simulator, starts[0], gain, HORIZON)
    batch, batch_s = timed(simulator.run, starts, gain, HORIZON)

    # The reference has no floor: compare only robots that stayed up.
    reference_errors, tilt_errors, reference_s = [], [], 0.0
    for i in range(args.reference_count):
        reference, seconds = timed(solve_ivp_reference, simulator, starts[i], gain, HORIZON)
        reference_s += seconds
        if not batch.fallen[i]:
            reference_errors.append(float(np.max(np.abs(reference - batch.states[:, i]))))
            tilt_errors.append(float(np.max(np.abs(reference[:, 1] - batch.states[:, i, 1]))))
    reference_loop_s = reference_s / args.reference_count * BATCH

    tilts = np.radians(np.linspace(-30.0, 30.0, MAP_SHAPE[0]))
    rates = np.radians(np.linspace(-200.0, 200.0, MAP_SHAPE[1]))
    criterion = recovery.RecoveryCriterion(horizon=HORIZON)
    (codes, _), map_s = timed(recovery.recovery_map, simulator, gain, tilts, rates, criterion)
    angle, angle_s = timed(recovery.recovery_angles, simulator, gain, criterion)

    results = {
        'machine': machine(),
        'setup': {'parameter_set': robot.name, 'control_rate_hz': 1.0 / simulator.control_period,
                  'physics_step_s': simulator.physics_step, 'horizon_s': HORIZON, 'motor_limits': True,
                  'actuator_lag_s': simulator.lag_time_constant, 'gain': gain.tolist()},
        'single_trajectory': {
            'batch_sim_wall_s': single_s, 'batch_sim_sim_s_per_wall_s': HORIZON / single_s,
            'scipy_wall_s': reference_single_s, 'scipy_sim_s_per_wall_s': HORIZON / reference_single_s,
            'speedup_vs_scipy': reference_single_s / single_s,
        },
        'batch_1000': {
            'batch_sim_wall_s': batch_s, 'batch_sim_sim_s_per_wall_s': BATCH * HORIZON / batch_s,
            'scipy_loop_wall_s_scaled': reference_loop_s, 'scipy_loop_timed_on': args.reference_count,
            'speedup_vs_scipy': reference_loop_s / batch_s,
            'max_abs_state_difference_vs_scipy': max(reference_errors, default=float('nan')),
            'max_abs_tilt_difference_vs_scipy_deg': math.degrees(max(tilt_errors, default=float('nan'))),
            'compared_trajectories_that_stayed_up': len(reference_errors),
        },
        'roa_map_1000_points': {'wall_s': map_s, 'goal_s': 10.0, 'meets_goal': map_s < 10.0,
                                'recovered_fraction': float(np.mean(codes == recovery.RECOVERED))},
        'recovery_angle_search': {'wall_s': angle_s, 'recovery_deg': math.degrees(angle.angle[0])},
        'final_tilt_of_single_run_deg': math.degrees(single.final_states[0, 1]),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + '\n')
    one, many = results['single_trajectory'], results['batch_1000']
    print(f"machine: {results['machine']['cpu']}, {results['machine']['cores']} cores")
    print(f"one trajectory ({HORIZON:.0f} s): batch sim {one['batch_sim_sim_s_per_wall_s']:.1f} sim-s/wall-s, "
          f"scipy {one['scipy_sim_s_per_wall_s']:.2f} sim-s/wall-s, ratio {one['speedup_vs_scipy']:.1f}x")
    print(f"1000 trajectories: batch sim {batch_s:.2f} s, scipy loop {reference_loop_s:.0f} s "
          f"(timed on {args.reference_count}), ratio {many['speedup_vs_scipy']:.0f}x, "
          f"max |state difference| {many['max_abs_state_difference_vs_scipy']:.1e}, "
          f"|tilt difference| {many['max_abs_tilt_difference_vs_scipy_deg']:.1e} deg, "
          f"over the {many['compared_trajectories_that_stayed_up']} that stayed up")
    print(f"1000-point region-of-attraction map: {map_s:.2f} s (goal < 10 s)")
    print(f"one recovery angle ({math.degrees(angle.angle[0]):.2f} deg): {angle_s:.2f} s")
    print(f'written to {args.out}')


if __name__ == '__main__':
    main()
