"""The [θ, bias] Kalman filter and the balance-state estimator, without ROS."""

import math

import numpy as np
import pytest

from balbot_estimator.balance_state import BalanceStateEstimator
from balbot_estimator.tilt_kalman import TiltKalman
from balbot_model import params
from balbot_model.health import Health
from balbot_model.imu_axes import ImuAxes

PERIOD = 0.005
GRAVITY = 9.81
ACCEL_STD = GRAVITY * math.radians(math.sqrt(0.342))  # §6.1: the tilt error variance is 0.342 deg²
GYRO_STD = math.radians(0.1)  # A.2


def paper_filter():
    estimator = params.load('mr_struggles_v1_1').estimator
    return TiltKalman(estimator.angle_process_variance, estimator.bias_process_variance,
                      estimator.angle_measurement_variance, PERIOD)


def still_imu(angle, rate_offset, rng, accel_std=ACCEL_STD, gyro_std=GYRO_STD):
    """One IMU sample of a robot held at ``angle`` (REP-103 axes)."""
    rate = np.array([0.0, rate_offset, 0.0]) + rng.normal(0.0, gyro_std, 3)
    accel = np.array([-GRAVITY * math.sin(angle), 0.0, GRAVITY * math.cos(angle)]) + rng.normal(0.0, accel_std, 3)
    return rate, accel


def test_estimate_converges_to_a_constant_angle_under_the_papers_noise():
    rng = np.random.default_rng(1)
    kalman, axes, truth = paper_filter(), ImuAxes(), math.radians(4.0)
    kalman.initialize(0.0, 0.0)
    errors, raw_errors = [], []
    for _ in range(2000):
        rate, accel = still_imu(truth, 0.0, rng)
        kalman.step(PERIOD, axes.pitch_rate(rate), axes.accel_tilt(accel))
        errors.append(kalman.angle - truth)
        raw_errors.append(axes.accel_tilt(accel) - truth)
    settled, raw = np.array(errors[1000:]), np.array(raw_errors[1000:])
    assert abs(settled.mean()) < math.radians(0.1)
    assert settled.std() < 0.5 * raw.std()  # smoother than the accelerometer alone


def test_bias_converges_to_an_injected_gyro_offset():
    rng = np.random.default_rng(2)
    kalman, axes, offset = paper_filter(), ImuAxes(), math.radians(2.87)  # §6.1
    kalman.initialize(0.0, 0.0)
    for _ in range(6000):
        rate, accel = still_imu(0.0, offset, rng)
        kalman.step(PERIOD, axes.pitch_rate(rate), axes.accel_tilt(accel))
    assert kalman.bias == pytest.approx(offset, abs=math.radians(0.1))


def test_imu_axes_for_an_imu_mounted_upside_down_and_turned():
    # IMU z down, y forward: forward = +y, up = -z, pitch about -x.
    axes = ImuAxes(forward='+y', up='-z', pitch='-x')
    angle = math.radians(7.0)
    accel = np.array([0.0, -GRAVITY * math.sin(angle), -GRAVITY * math.cos(angle)])
    assert axes.accel_tilt(accel) == pytest.approx(angle)
    assert axes.pitch_rate(np.array([-0.3, 0.0, 0.0])) == pytest.approx(0.3)
    with pytest.raises(ValueError, match='three different axes'):
        ImuAxes(forward='+x', up='+x', pitch='+y')
    with pytest.raises(ValueError, match='must be one of'):
        ImuAxes(forward='+w')


def make_estimator(**kwargs):
    health = Health()
    estimator = BalanceStateEstimator(paper_filter(), ImuAxes(), health, **kwargs)
    return estimator, health


def feed(estimator, stamps, angle=0.0, wheel=0.3, offset=0.0, rng=None):
    rng = rng or np.random.default_rng(0)
    states = []
    for stamp in stamps:
        estimator.on_wheels(stamp, [wheel, wheel], [0.0, 0.0])
        states.append(estimator.on_imu(stamp, *still_imu(angle, offset, rng)))
    return states


def test_state_forms_phi_from_the_relative_encoder_angle_plus_theta():
    estimator, health = make_estimator(calibration_samples=100)
    states = feed(estimator, np.arange(1500) * PERIOD, angle=math.radians(3.0), wheel=0.3, offset=0.05)
    assert all(s is None for s in states[:100])  # calibrating: no state, so no torque
    last = states[-1]
    assert last.theta == pytest.approx(math.radians(3.0), abs=math.radians(0.4))
    assert last.phi == pytest.approx(0.3 + last.theta, abs=1e-12)  # φ = ψ + θ
    assert last.bias == pytest.approx(0.05, abs=0.005)
    assert health.total_rejected == 0


@pytest.mark.parametrize(
    ('bad', 'reason'),
    [
        (lambda e, t: e.on_imu(t, [math.nan, 0, 0], [0, 0, 9.81]), 'imu_not_finite'),
        (lambda e, t: e.on_imu(t, [0, 0, 0], [math.inf, 0, 9.81]), 'imu_not_finite'),
        (lambda e, t: e.on_imu(t, [0, 100.0, 0], [0, 0, 9.81]), 'imu_absurd_rate'),
        (lambda e, t: e.on_imu(t, [0, 0, 0], [0, 0, 0]), 'imu_absurd_accel'),
        (lambda e, t: e.on_imu(t - PERIOD, [0, 0, 0], [0, 0, 9.81]), 'imu_duplicate_stamp'),
        (lambda e, t: e.on_imu(t - 10 * PERIOD, [0, 0, 0], [0, 0, 9.81]), 'imu_out_of_order'),
        (lambda e, t: e.on_wheels(t, [math.nan, 0.0], [0.0, 0.0]), 'wheels_not_finite'),
        (lambda e, t: e.on_wheels(t - 10 * PERIOD, [0.0, 0.0], [0.0, 0.0]), 'wheels_out_of_order'),
        # Closer than a sensor of the loop samples: a second writer's (balbot_model.topic_writers).
        (lambda e, t: e.on_imu(t - 0.6 * PERIOD, [0, 0, 0], [0, 0, 9.81]), 'imu_too_frequent'),
        (lambda e, t: e.on_wheels(t - 0.6 * PERIOD, [0.3, 0.3], [0.0, 0.0]), 'wheels_too_frequent'),
    ],
)
def test_bad_samples_are_rejected_counted_and_survived(bad, reason):
    estimator, health = make_estimator(calibration_samples=0, min_sample_spacing=0.5 * PERIOD)
    stamps = np.arange(50) * PERIOD
    feed(estimator, stamps)
    before = estimator.kalman.angle
    assert bad(estimator, stamps[-1] + PERIOD) is None
    assert health.rejected[reason] == 1
    assert estimator.kalman.angle == before  # the rejected sample changed nothing
    later = feed(estimator, stamps[-1] + PERIOD * np.arange(1, 20))
    assert later[-1] is not None and math.isfinite(later[-1].theta)


def test_stale_wheels_give_no_state():
    estimator, health = make_estimator(calibration_samples=0, wheel_timeout=0.1)
    feed(estimator, np.arange(20) * PERIOD)
    rng = np.random.default_rng(5)
    states = [estimator.on_imu(0.1 + k * PERIOD, *still_imu(0.0, 0.0, rng)) for k in range(40)]
    assert states[0] is not None and states[-1] is None
    assert health.rejected['wheels_stale'] > 0


def robot_file_estimator(**kwargs):
    """The estimator as config/balbot.yaml sets it: it trusts the gyro, so a wrong tilt lingers."""
    health = Health()
    kalman = TiltKalman(1.0662e-07, 2.1324e-07, 1.04179e-02, PERIOD)
    return BalanceStateEstimator(kalman, ImuAxes(), health, calibration_samples=0, **kwargs), health


@pytest.mark.parametrize('resync_angle', [0.5, 0.0])
def test_a_jump_of_the_body_resyncs_the_tilt_within_a_tenth_of_a_second(resync_angle):
    """sim/reset: the twin jumps from the ground (90°) to 5°, held still, with no rotation for the gyro."""
    estimator, health = robot_file_estimator(resync_angle=resync_angle)
    on_ground = feed(estimator, [k * PERIOD for k in range(400)], angle=math.radians(90.0))
    assert on_ground[-1].theta == pytest.approx(math.radians(90.0), abs=math.radians(2.0))
    upright = feed(estimator, [(400 + k) * PERIOD for k in range(100)], angle=math.radians(5.0))
    after_a_tenth = [s.theta for s in upright[20:]]
    if resync_angle:
        assert estimator.resyncs == 1
        assert max(abs(theta - math.radians(5.0)) for theta in after_a_tenth) < math.radians(1.5)
    else:  # what the resync is for: without it the estimate is still 30° off half a second later
        assert estimator.resyncs == 0 and min(after_a_tenth) > math.radians(35.0)
    assert health.total_rejected == 0


def test_short_accelerometer_transients_while_balancing_do_not_resync():
    """A torque reversal bends θ_acc by tens of degrees for a few ms: no resync, the estimate holds."""
    estimator, _ = robot_file_estimator()
    rng = np.random.default_rng(4)
    stamps = [k * PERIOD for k in range(2000)]
    for k, stamp in enumerate(stamps):
        estimator.on_wheels(stamp, [0.0, 0.0], [0.0, 0.0])
        spike = math.radians(40.0) * (1 if k % 40 < 2 else 0) * (-1) ** (k // 40)  # 10 ms of 40°, every 0.2 s
        estimator.on_imu(stamp, *still_imu(spike, 0.0, rng))
    assert estimator.resyncs == 0
    assert estimator.take_disagreement_max() < math.radians(10.0)
    assert abs(estimator.kalman.angle) < math.radians(2.0)


def test_one_future_stamped_sample_is_rejected_and_locks_nothing_out():
    estimator, health = make_estimator(calibration_samples=0)
    rng = np.random.default_rng(5)
    clock = 5000.0
    states = []
    for k in range(100):
        stamp = clock + k * PERIOD
        estimator.on_wheels(stamp, [0.0, 0.0], [0.0, 0.0], now=stamp)
        if k == 50:  # one sample 1000 s ahead of the clock, as a hostile publisher sent it
            estimator.on_imu(stamp + 1000.0, *still_imu(0.0, 0.0, rng), now=stamp)
        states.append(estimator.on_imu(stamp, *still_imu(0.0, 0.0, rng), now=stamp))
    assert health.rejected['imu_stamp_future'] == 1
    assert all(state is not None for state in states[60:]), 'the real samples after it were locked out'
    estimator.on_imu(clock - 10.0, *still_imu(0.0, 0.0, rng), now=clock + 0.5)
    assert health.rejected['imu_stamp_stale'] == 1


def test_a_stream_refused_as_out_of_order_is_resynchronised():
    """A source restarted with an earlier clock, with the clock check off (a replay): it recovers."""
    estimator, health = make_estimator(calibration_samples=0, max_clock_offset=0.0, resync_after=1.0)
    states = feed(estimator, [100.0 + k * PERIOD for k in range(100)])
    assert states[-1] is not None
    restarted = [10.0 + k * PERIOD for k in range(400)]  # 2 s of samples, all older than the last one
    rng = np.random.default_rng(6)
    later = []
    for k, stamp in enumerate(restarted):
        now = 100.5 + k * PERIOD
        estimator.on_wheels(stamp, [0.3, 0.3], [0.0, 0.0], now=now)
        later.append(estimator.on_imu(stamp, *still_imu(0.0, 0.0, rng), now=now))
    assert estimator.stream_resyncs == 2  # imu and wheels
    assert health.rejected['imu_out_of_order'] == pytest.approx(200, abs=2)  # 1 s of them, then resync
    assert all(state is not None for state in later[-150:])


def test_implausible_wheel_rates_and_angle_jumps_are_rejected():
    estimator, health = make_estimator(calibration_samples=0, max_wheel_rate=200.0)
    feed(estimator, [k * PERIOD for k in range(50)], wheel=0.3)
    estimator.on_wheels(50 * PERIOD, [1e6, 1e6], [1e6, 1e6])  # the fault-injection run's values
    estimator.on_wheels(51 * PERIOD, [1e6, 1e6], [0.0, 0.0])  # a plausible rate, an impossible step
    estimator.on_wheels(52 * PERIOD, [0.3 + 200.0 * 3 * PERIOD, 0.3], [0.0, 0.0])  # at the limit: fine
    assert health.rejected['wheels_absurd_rate'] == 1
    assert health.rejected['wheels_angle_jump'] == 1
    assert estimator.wheel_angle == pytest.approx(0.3 + 200.0 * 3 * PERIOD / 2)
