"""How sure is the robot to recover? A Monte-Carlo robustness study, serial or on Dask (issue 29).

Run ``robustness`` (installed) or ``python -m balbot_controller.robustness``;
``--help`` lists the options, docs/robustness.md explains the study.

The controller is the shipped one, designed once on the nominal parameter
set exactly as lqr_node designs it (LQR on the linearised nominal model,
:func:`shipped_gain`), or with ``--controller mpc`` mpc_node's plan within
the nominal battery (:class:`balbot_controller.mpc.VoltageMpc` on the nominal
set with the same weights, one copy per simulated robot, solved in Python:
about 40 times slower than the LQR's stacked rows); the plant is each of N parameter sets drawn from the
tolerances (:mod:`balbot_controller.tolerances`). Every drawn robot starts
at rest from each tilt, [0, θ0, 0, 0], and runs the closed loop of
:class:`balbot_model.batch_sim.BatchSimulator` with the motors' limits and
the actuator lag on (as region_of_attraction runs it); *recovered* is
:class:`balbot_controller.recovery.RecoveryCriterion`'s verdict.

Reported: the recovery probability per tilt with a 95 % Wilson interval,
each parameter's sensitivity (:func:`tercile_sensitivity`), and a plot.

Speed: each chunk of drawn robots runs as one batch at every tilt
(:mod:`balbot_controller.stacked_sim`), bit for bit what one robot at a
time computes.

Determinism. Sample i's parameters come from its own block of the seed's
random stream (:func:`balbot_controller.tolerances.uniform_draws`), each row
of a stacked run is independent of the others, and chunk results are put
back by sample index: the report depends on the seed, the tolerances and
the settings only, never on the chunk size, the worker count or the order
tasks finish in. Timings never enter ``--json``.
"""

import argparse
import json
import math
import os
import sys
import time
import uuid
from dataclasses import dataclass, field

import numpy as np
import scipy.stats

from balbot_controller.lqr_design import WeightError, shipped_gain
from balbot_controller.mpc import MpcPolicy, VoltageMpc
from balbot_controller.recovery import OUTCOME_NAMES, RECOVERED, RecoveryCriterion
from balbot_controller.stacked_sim import simulate_robots
from balbot_controller.tolerances import ToleranceError, load_tolerances, shipped_tolerances_path
from balbot_model import params
from balbot_model.batch_sim import DEFAULT_PHYSICS_STEP

__all__ = [
    'CHUNK_SIMULATIONS',
    'DEFAULT_TILTS_DEG',
    'SENSITIVITY_DEFINITION',
    'ChunkResult',
    'StudyResult',
    'StudySpec',
    'build_spec',
    'default_chunk_samples',
    'main',
    'plan_chunks',
    'plot_study',
    'run_chunk',
    'run_study',
    'summarize',
    'tercile_sensitivity',
    'text_report',
    'tilt_label',
    'wilson_interval',
]

DEFAULT_PARAMETER_SET = 'mr_struggles_v1_1'
DEFAULT_TILTS_DEG = (5.0, 10.0, 15.0, 20.0)
DEFAULT_SAMPLES = 1000
# Simulations (drawn robots x tilts) per task. Measured here (5 s horizon, 1 ms RK4 step, one core, the
# shipped tolerances): a stacked run costs ~2 s of per-step overhead plus ~1.5 ms a simulation, 2.0 s for
# 256 rows and 3.4 s for 1024, so a task cannot be made shorter than ~2 s, only less efficient: 1024 rows
# give ~3.4 s tasks at 3.4 ms a simulation (256 rows: 8 ms) and ~50 MB of trajectories per task.
CHUNK_SIMULATIONS = 1024
# Re-runs of a task that raised. A worker that dies is handled by the scheduler itself, which re-runs its
# tasks elsewhere (up to distributed.scheduler.allowed-failures times); retries cover a task that failed
# in a live worker (a MemoryError under a neighbour's load). A wrong input fails every try alike.
TASK_RETRIES = 2
SENSITIVITY_DEFINITION = (
    'P(recovered | parameter in its top third of draws) - P(recovered | bottom third), '
    'at sensitivity_tilt_deg, the tilt whose recovery probability is closest to 0.5; '
    'null for a parameter that does not vary')


# ----------------------------------------------------------------------------------------------------
# The controller


# ----------------------------------------------------------------------------------------------------
# The study, chunk by chunk


@dataclass(frozen=True)
class StudySpec:
    """Everything a chunk needs; small and picklable, sent with every task.

    :param nominal_document: the nominal parameter set as parsed YAML.
    :param nominal_source: its name or path, for messages.
    :param tolerances: bound :class:`~balbot_controller.tolerances.Tolerances`.
    :param gain: K (u = −Kx) of the shipped controller, 4 floats.
    :param weights: the weights K was designed with, and their origin.
    :param tilts: start tilts [rad].
    :param criterion: :class:`~balbot_controller.recovery.RecoveryCriterion`.
    :param seed: the random stream's seed.
    :param samples: N, drawn robots.
    :param physics_step: largest RK4 step [s].
    """

    nominal_document: dict
    nominal_source: str
    tolerances: object
    gain: tuple
    weights: dict
    tilts: tuple
    criterion: RecoveryCriterion
    seed: int
    samples: int
    physics_step: float = DEFAULT_PHYSICS_STEP
    controller: str = 'lqr'
    nominal_name: str = field(default='')


@dataclass(frozen=True)
class ChunkResult:
    """One task's work: samples ``start`` to ``stop`` − 1.

    :param values: the varied parameters in SI, shape (n, parameters).
    :param outcomes: outcome codes, shape (n, tilts).
    :param seconds: compute time of the task [s] (for timing only, never in a report).
    """

    start: int
    stop: int
    values: np.ndarray
    outcomes: np.ndarray
    seconds: float


@dataclass(frozen=True)
class StudyResult:
    """All chunks put together by sample index.

    :param values: shape (N, parameters), SI.
    :param outcomes: shape (N, tilts), outcome codes.
    :param compute_seconds: sum of the tasks' compute time [s].
    :param wall_seconds: from the first submit to the last result [s].
    :param chunks: number of tasks.
    """

    values: np.ndarray
    outcomes: np.ndarray
    compute_seconds: float
    wall_seconds: float
    chunks: int


def build_spec(parameter_set=DEFAULT_PARAMETER_SET, tolerances=None, samples=DEFAULT_SAMPLES,
               tilts_deg=DEFAULT_TILTS_DEG, seed=0, criterion=None, physics_step=DEFAULT_PHYSICS_STEP,
               weights='robot-file', gain=None, controller='lqr'):
    """A :class:`StudySpec` from user-level settings; refuses bad tolerances with ToleranceError.

    :param parameter_set: shipped name or YAML path of the nominal set.
    :param tolerances: a tolerances file path, a parsed
        :class:`~balbot_controller.tolerances.Tolerances`, or None for the shipped one.
    :param tilts_deg: start tilts [deg] (user-facing; the spec holds radians).
    :param criterion: RecoveryCriterion (default: recovery's 1°, 5 s, 1 s).
    :param weights: see :func:`shipped_gain`.
    :param gain: a K to use instead of the shipped design (tests), shape (4,).
    :param controller: ``'lqr'`` (K) or ``'mpc'`` (mpc_node's plan, with the weights K was designed with).
    """
    if controller not in ('lqr', 'mpc'):
        raise ValueError(f"controller must be 'lqr' or 'mpc', got {controller!r}")
    path, document = params.load_document(parameter_set)
    nominal = params.from_dict(document, source=str(path))
    if tolerances is None or isinstance(tolerances, (str, os.PathLike)):
        tolerances = load_tolerances(tolerances or shipped_tolerances_path())
    tolerances.bind(document, source=str(path))
    if gain is None:
        gain, weight_info = shipped_gain(nominal, weights)
    else:
        weight_info = {'from': 'given gain'}
    tilts = tuple(math.radians(float(t)) for t in tilts_deg)
    return StudySpec(nominal_document=document, nominal_source=str(path), tolerances=tolerances,
                     gain=tuple(float(k) for k in gain), weights=weight_info, tilts=tilts,
                     criterion=criterion or RecoveryCriterion(), seed=int(seed), samples=int(samples),
                     physics_step=float(physics_step), controller=controller, nominal_name=nominal.name)


def run_chunk(spec, start, stop):
    """Draw samples ``start`` to ``stop`` − 1, build and validate each set, simulate every tilt.

    The task each Dask worker runs (module-level, so it pickles by reference).
    """
    started = time.perf_counter()
    drawn = spec.tolerances.draw(spec.seed, start, stop)
    robots = [spec.tolerances.robot(spec.nominal_document, row, source=f'{spec.nominal_source} (sample {start + i})')
              for i, row in enumerate(drawn)]
    values = np.array([spec.tolerances.si_values(robot) for robot in robots], dtype=float).reshape(
        len(robots), len(spec.tolerances.entries))
    outcomes = simulate_robots(robots, controller_law(spec), spec.tilts, spec.criterion, spec.physics_step)
    return ChunkResult(start, stop, values, outcomes, time.perf_counter() - started)


def controller_law(spec):
    """K for the LQR, or a fresh :class:`MpcPolicy` designed on the nominal set for the MPC."""
    if spec.controller == 'lqr':
        return np.asarray(spec.gain)
    if 'state_weights' not in spec.weights:
        raise ValueError('--controller mpc needs weights, not a given gain')
    nominal = params.from_dict(spec.nominal_document, source=spec.nominal_source)
    return MpcPolicy(VoltageMpc(nominal, state_weights=spec.weights['state_weights'],
                                input_weight=spec.weights['input_weight']))


def default_chunk_samples(tilt_count, samples, workers=1):
    """Samples per task: :data:`CHUNK_SIMULATIONS` simulations, fewer where that leaves a worker idle.

    The chunk size never changes the result (module docstring), only the time.
    """
    per_chunk = max(1, CHUNK_SIMULATIONS // max(1, tilt_count))
    return max(1, min(per_chunk, -(-samples // max(1, workers))))


def plan_chunks(samples, chunk_samples):
    """(start, stop) of each task, in sample order."""
    if chunk_samples < 1:
        raise ValueError(f'chunk_samples must be >= 1, got {chunk_samples}')
    return [(start, min(start + chunk_samples, samples)) for start in range(0, samples, chunk_samples)]


class _Progress:
    """A line on stderr (or ``log``) at each further ~10 % of the tasks done."""

    def __init__(self, total, log, on_progress=None):
        self.total, self.log, self.on_progress = total, log, on_progress
        self.done, self.reported, self.started = 0, 0, time.perf_counter()

    def step(self):
        self.done += 1
        tenth = self.done * 10 // self.total
        if self.log is not None and tenth > self.reported:
            self.reported = tenth
            self.log(f'robustness: {100 * self.done // self.total} % ({self.done}/{self.total} tasks, '
                     f'{time.perf_counter() - self.started:.1f} s)')
        if self.on_progress is not None:
            self.on_progress(self.done, self.total)


def _stderr(line):
    print(line, file=sys.stderr, flush=True)


def run_study(spec, scheduler='none', workers=None, chunk_samples=None, client=None, log=_stderr,
              on_progress=None):
    """Run every chunk and put the results together by sample index.

    :param scheduler: ``'none'`` (serial, in this process), ``'local'`` (a
        ``distributed.LocalCluster`` of ``workers`` processes, one thread
        each, started and closed here) or a scheduler address such as
        ``'tcp://host:8786'`` (join that cluster). Ignored if ``client`` is given.
    :param workers: LocalCluster size; default the cores this process may use.
    :param chunk_samples: samples per task; default :func:`default_chunk_samples`.
    :param client: a ``distributed.Client`` to use (e.g. the benchmark's).
    :param log: a function taking one progress line, or None.
    :param on_progress: called as ``on_progress(done, total)`` after each task.
    :returns: :class:`StudyResult`.
    """
    workers = workers or len(os.sched_getaffinity(0))
    if client is None and scheduler == 'none':
        chunks = plan_chunks(spec.samples, chunk_samples or default_chunk_samples(len(spec.tilts), spec.samples))
        progress = _Progress(len(chunks), log, on_progress)
        started = time.perf_counter()
        results = []
        for start, stop in chunks:
            results.append(run_chunk(spec, start, stop))
            progress.step()
        return _assemble(spec, results, time.perf_counter() - started)
    from distributed import Client, LocalCluster

    cluster = None
    own_client = client is None
    try:
        if client is None and scheduler == 'local':
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        elif client is None:
            client = Client(scheduler)
        slots = sum(client.nthreads().values()) or workers
        chunks = plan_chunks(spec.samples,
                             chunk_samples or default_chunk_samples(len(spec.tilts), spec.samples, slots))
        return _run_on(client, spec, chunks, log, on_progress)
    finally:
        if own_client and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def _run_on(client, spec, chunks, log, on_progress):
    from distributed import as_completed

    session = uuid.uuid4().hex[:8]  # unique task keys per run, so two studies on one cluster never share one
    started = time.perf_counter()
    futures = {client.submit(run_chunk, spec, start, stop, key=f'robustness-{session}-{index:06d}',
                             retries=TASK_RETRIES): index
               for index, (start, stop) in enumerate(chunks)}
    progress = _Progress(len(chunks), log, on_progress)
    results = [None] * len(chunks)
    for future in as_completed(futures):
        results[futures[future]] = future.result()  # re-raises a task's error here
        future.release()
        progress.step()
    return _assemble(spec, results, time.perf_counter() - started)


def _assemble(spec, results, wall):
    results = sorted(results, key=lambda chunk: chunk.start)
    edges = [0] + [edge for chunk in results for edge in (chunk.start, chunk.stop)] + [spec.samples]
    if any(a != b for a, b in zip(edges[::2], edges[1::2], strict=True)):  # each stop is the next start
        raise RuntimeError(f'the tasks do not cover samples 0-{spec.samples - 1} once each')
    return StudyResult(values=np.concatenate([chunk.values for chunk in results]),
                       outcomes=np.concatenate([chunk.outcomes for chunk in results]),
                       compute_seconds=sum(chunk.seconds for chunk in results), wall_seconds=wall,
                       chunks=len(results))


# ----------------------------------------------------------------------------------------------------
# Statistics


def wilson_interval(successes, trials):
    """The 95 % Wilson score interval for a binomial proportion, (low, high) in [0, 1] (scipy's ``binomtest``).

    Unlike p ± z·√(p(1−p)/n) it stays inside [0, 1] and is not empty at 0
    or n successes: with none of 40, [0, 0.088].
    """
    interval = scipy.stats.binomtest(successes, trials).proportion_ci(confidence_level=0.95, method='wilson')
    return float(interval.low), float(interval.high)


def tercile_sensitivity(values, recovered):
    """Sensitivity of recovery to one parameter: top third's recovery rate minus the bottom third's.

    Draws are ranked by the parameter (ties by sample index); of N draws the
    ⌊N/3⌋ lowest and the ⌊N/3⌋ highest are compared. Positive: more of the
    parameter helps. The other parameters are drawn independently, so this
    is the parameter's marginal effect across the tolerances of the rest.

    :param values: the parameter's draws, shape (N,).
    :param recovered: whether each draw recovered, shape (N,) bool.
    :returns: (difference, its standard error) or (None, None) if the
        parameter does not vary or N < 3.
    """
    values = np.asarray(values, dtype=float)
    recovered = np.asarray(recovered, dtype=bool)
    third = values.size // 3
    if third == 0 or np.all(values == values[0]):
        return None, None
    order = np.argsort(values, kind='stable')
    low, high = recovered[order[:third]].mean(), recovered[order[-third:]].mean()
    error = math.sqrt(low * (1.0 - low) / third + high * (1.0 - high) / third)
    return float(high - low), error


def tilt_label(tilt):
    """A tilt [rad] as the report's key, in degrees: '5.0', '12.5'."""
    return repr(round(math.degrees(tilt), 6))


def summarize(spec, result):
    """The report as plain data; deterministic (no timings, workers or chunking): ``--json`` prints it."""
    labels = [tilt_label(t) for t in spec.tilts]
    names = spec.tolerances.names
    recovered = result.outcomes == RECOVERED
    n = result.outcomes.shape[0]
    probability, confidence, outcomes = {}, {}, {}
    for j, label in enumerate(labels):
        count = int(recovered[:, j].sum())
        probability[label] = count / n
        confidence[label] = list(wilson_interval(count, n))
        outcomes[label] = {name: int(np.sum(result.outcomes[:, j] == code)) for code, name in enumerate(OUTCOME_NAMES)}
    # the most uncertain tilt (first of equals): where a parameter can move the probability most
    headline = min(range(len(labels)), key=lambda j: abs(probability[labels[j]] - 0.5))
    per_tilt = {name: {label: tercile_sensitivity(result.values[:, i], recovered[:, j])[0]
                       for j, label in enumerate(labels)} for i, name in enumerate(names)}
    sensitivity, error = {}, {}
    for i, name in enumerate(names):
        sensitivity[name], error[name] = tercile_sensitivity(result.values[:, i], recovered[:, headline])
    return {
        'samples': n,
        'recovery_probability': probability,
        'confidence': confidence,
        'sensitivity': sensitivity,
        'seed': spec.seed,
        'controller': spec.controller,
        'parameter_set': spec.nominal_name,
        'tilts_deg': [float(label) for label in labels],
        'outcomes': outcomes,
        'confidence_level': 0.95,
        'confidence_method': 'Wilson score interval',
        'sensitivity_tilt_deg': float(labels[headline]),
        'sensitivity_standard_error': error,
        'sensitivity_per_tilt': per_tilt,
        'sensitivity_definition': SENSITIVITY_DEFINITION,
        'gain': list(spec.gain),
        'weights': spec.weights,
        'criterion': {'band_deg': math.degrees(spec.criterion.band), 'horizon_s': spec.criterion.horizon,
                      'dwell_s': spec.criterion.dwell},
        'physics_step_s': spec.physics_step,
        'tolerances': {entry.parameter: entry.describe() for entry in spec.tolerances.entries},
    }


# ----------------------------------------------------------------------------------------------------
# Report, plot, command line


def text_report(summary):
    """The summary as a few plain tables."""
    lines = [f"{summary['parameter_set']}: {summary['samples']} drawn robots, seed {summary['seed']}, "
             f"K = [{', '.join(f'{k:.4g}' for k in summary['gain'])}] from the {summary['weights']['from']}",
             '', f"{'tilt [deg]':>10} {'recovered':>10} {'P':>7} {'95 % CI':>17} {'unsettled':>10} {'fell':>6}"]
    for label, p in summary['recovery_probability'].items():
        low, high = summary['confidence'][label]
        counts = summary['outcomes'][label]
        lines.append(f"{label:>10} {counts['recovered']:>10} {p:>7.3f} {f'[{low:.3f}, {high:.3f}]':>17} "
                     f"{counts['unsettled']:>10} {counts['fell']:>6}")
    lines += ['', f"sensitivity at {summary['sensitivity_tilt_deg']} deg "
                  '(P(recovered) of the top third of a parameter minus the bottom third):']
    ranked = sorted(summary['sensitivity'].items(), key=lambda item: -abs(item[1]) if item[1] is not None else 1.0)
    for name, value in ranked:
        error = summary['sensitivity_standard_error'][name]
        shown = 'does not vary' if value is None else f'{value:+.3f} ± {error:.3f}'
        lines.append(f'  {name:<30} {shown}')
    return '\n'.join(lines)


def plot_study(summary, path):
    """Recovery probability vs tilt with its 95 % band, and the sensitivities as bars; PNG."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    tilts = summary['tilts_deg']
    labels = list(summary['recovery_probability'])
    p = np.array([summary['recovery_probability'][k] for k in labels])
    band = np.array([summary['confidence'][k] for k in labels])
    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={'width_ratios': [1, 1.2]})
    left.fill_between(tilts, band[:, 0], band[:, 1], alpha=0.25, label='95 % Wilson interval')
    left.plot(tilts, p, 'o-', label='recovered')
    left.set(xlabel='start tilt at rest [deg]', ylabel='P(recovered)', ylim=(-0.03, 1.03),
             title=f"{summary['parameter_set']}, {summary['samples']} drawn robots")
    left.grid(alpha=0.3)
    left.legend(loc='lower left')
    varied = [(n, v, summary['sensitivity_standard_error'][n]) for n, v in summary['sensitivity'].items()
              if v is not None]
    varied.sort(key=lambda item: abs(item[1]))
    names = [n for n, _v, _e in varied]
    right.barh(names, [v for _n, v, _e in varied], xerr=[e for _n, _v, e in varied],
               color=['tab:green' if v >= 0 else 'tab:red' for _n, v, _e in varied])
    right.axvline(0.0, color='k', linewidth=0.8)
    right.set(xlabel='P(top third) − P(bottom third)', xlim=(-1.05, 1.05),
              title=f"sensitivity at {summary['sensitivity_tilt_deg']} deg")
    right.grid(axis='x', alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def _positive(kind):
    def parse(text):
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
        return value

    return parse


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--controller', default='lqr', choices=('lqr', 'mpc'),
                        help="the controller under test (lqr: the shipped LQR; mpc: mpc_node's plan, ~40x slower)")
    parser.add_argument('--parameter-set', default=DEFAULT_PARAMETER_SET, help='nominal set: shipped name or path')
    parser.add_argument('--tolerances', help='tolerances YAML (default: the shipped '
                        'parameter_sets/tolerances/mr_struggles_v1_1_tolerances.yaml)')
    parser.add_argument('--samples', type=_positive(int), default=DEFAULT_SAMPLES, help='drawn robots N')
    parser.add_argument('--tilts', type=float, nargs='+', default=list(DEFAULT_TILTS_DEG), metavar='DEG',
                        help='start tilts at rest [deg] (default 5 10 15 20)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the draws (default 0)')
    parser.add_argument('--scheduler', default='local',
                        help="local (a LocalCluster here), none (serial, in-process) or tcp://HOST:PORT")
    parser.add_argument('--workers', type=_positive(int), help='LocalCluster processes (default: the cores)')
    parser.add_argument('--chunk-samples', type=_positive(int),
                        help=f'drawn robots per task (default {CHUNK_SIMULATIONS} simulations a task)')
    parser.add_argument('--weights', default='robot-file', choices=('robot-file', 'parameter-set'),
                        help="LQR weights of the shipped K: lqr_node's in config/balbot.yaml (default) "
                             "or the set's controller weights")
    parser.add_argument('--horizon', type=_positive(float), default=5.0, help='simulated time [s] (default 5)')
    parser.add_argument('--dwell', type=_positive(float), default=1.0, help='final settled time [s] (default 1)')
    parser.add_argument('--band', type=_positive(float), default=1.0, help='upright band [deg] (default 1)')
    parser.add_argument('--physics-step', type=_positive(float), default=DEFAULT_PHYSICS_STEP,
                        help='largest RK4 step [s] (default 1e-3)')
    parser.add_argument('--json', action='store_true', help='print the deterministic report as JSON')
    parser.add_argument('--plot', help='write the figure to this PNG')
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error('--seed must be >= 0')
    if not all(0.0 < t < 90.0 for t in args.tilts):
        parser.error('--tilts must be in (0, 90) deg')
    if len(set(args.tilts)) != len(args.tilts):
        parser.error('--tilts must not repeat a tilt')
    if args.scheduler not in ('local', 'none') and '://' not in args.scheduler:
        parser.error("--scheduler must be local, none or an address such as tcp://HOST:8786")
    return args


def _refuse(message):
    print(f'robustness: error: {message}', file=sys.stderr)
    return 2


def main(argv=None):
    args = parse_args(argv)
    try:
        criterion = RecoveryCriterion(band=math.radians(args.band), horizon=args.horizon, dwell=args.dwell)
        spec = build_spec(args.parameter_set, args.tolerances, args.samples, args.tilts, args.seed, criterion,
                          args.physics_step, args.weights, controller=args.controller)
    except (ToleranceError, params.ParameterError, WeightError, ValueError) as error:
        return _refuse(' '.join(str(error).split()))
    if spec.tolerances.parameter_set not in (None, spec.nominal_name):
        _stderr(f'robustness: warning: {spec.tolerances.source} was written for {spec.tolerances.parameter_set}, '
                f'the nominal set is {spec.nominal_name}')
    try:
        result = run_study(spec, args.scheduler, args.workers, args.chunk_samples)
    except (ToleranceError, params.ParameterError) as error:  # a drawn combination the field checks refuse
        return _refuse(' '.join(str(error).split()))
    summary = summarize(spec, result)
    simulations = result.outcomes.size
    timing = (f'robustness: {args.samples} samples x {len(spec.tilts)} tilts in {result.chunks} tasks on '
              f'scheduler {args.scheduler}: {result.wall_seconds:.1f} s wall, {result.compute_seconds:.1f} s of '
              f'compute, {1e3 * result.compute_seconds / args.samples:.1f} ms a sample '
              f'({1e3 * result.compute_seconds / simulations:.2f} ms a simulation)')
    if args.plot:
        plot_study(summary, args.plot)
    if args.json:
        print(json.dumps(summary, indent=1))
        _stderr(timing)
    else:
        print(text_report(summary))
        print(timing.removeprefix('robustness: '))
        if args.plot:
            print(f'figure: {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
