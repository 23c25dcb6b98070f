"""bench/complementary_filter.py: imu_tools' filter reduced to pitch, the estimator bench's peer."""

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
from complementary_filter import PitchComplementaryFilter  # noqa: E402

GRAVITY = 9.81
DT = 0.005


def still_at(theta):
    """Specific force of a still body tilted forward by ``theta`` (REP-103)."""
    return (-GRAVITY * math.sin(theta), 0.0, GRAVITY * math.cos(theta))


def test_first_sample_takes_the_accelerometer_tilt():
    assert PitchComplementaryFilter().update((0.0, 0.0, 0.0), still_at(0.1), DT) == pytest.approx(0.1, abs=1e-12)


def test_still_body_converges_and_learns_the_gyro_offset():
    complementary = PitchComplementaryFilter()
    complementary.update((0.0, 0.0, 0.0), still_at(0.0), DT)
    for _ in range(3000):  # held at 5° with the paper's 2.87 °/s zero-rate offset
        complementary.update((0.0, math.radians(2.87), 0.0), still_at(math.radians(5.0)), DT)
    assert complementary.pitch == pytest.approx(math.radians(5.0), abs=math.radians(0.01))
    assert complementary.bias[1] == pytest.approx(math.radians(2.87), rel=1e-3)


@pytest.mark.parametrize(('error', 'tolerance'), [(1.2, 1e-9), (0.2, 2e-3)])  # slerp exact, lerp close
def test_gain_acc_sets_the_step_towards_the_accelerometer(error, tolerance):
    complementary = PitchComplementaryFilter(do_bias_estimation=False, do_adaptive_gain=False)
    complementary.update((0.0, 0.0, 0.0), still_at(0.0), DT)
    complementary.update((0.0, 0.0, 0.0), still_at(error), DT)
    assert complementary.pitch == pytest.approx(0.01 * error, rel=tolerance)  # 1 % of the way


def test_adaptive_gain_ignores_the_accelerometer_far_from_one_g():
    complementary = PitchComplementaryFilter(do_bias_estimation=False)
    complementary.update((0.0, 0.0, 0.0), still_at(0.0), DT)
    tilted = tuple(1.25 * a for a in still_at(0.3))  # |a| 25 % above g: gain 0
    for _ in range(200):  # 1 s at 0.1 rad/s
        complementary.update((0.0, 0.1, 0.0), tilted, DT)
    assert complementary.pitch == pytest.approx(0.1, abs=1e-3)  # the gyro alone


def test_out_of_range_gains_are_refused():
    with pytest.raises(ValueError, match='gain_acc'):
        PitchComplementaryFilter(gain_acc=1.5)
