"""The balance law: saturation, fall latch, arming; the gap bridge and the latency histogram."""

import math

import numpy as np
import pytest

from balbot_controller.balance_controller import BalanceController
from balbot_controller.watchdog import GapBridge
from balbot_model.latency import LatencyHistogram

FALL_ANGLE = math.radians(45.0)
GAIN = np.array([-1.0, -57.4808, 0.1385, -7.7517])  # Table 3 row 1 in python-control's sign


def armed(max_torque=0.06, fall_angle=FALL_ANGLE):
    controller = BalanceController(GAIN, max_torque, fall_angle)
    controller.arm()
    return controller


def test_linear_region_is_minus_k_x():
    state = np.array([0.01, 0.0005, 0.0, 0.001])
    output = armed(max_torque=1.0).compute(state)
    assert output.torque == pytest.approx(-GAIN @ state)
    assert not output.saturated


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_saturation_at_max_torque(sign):
    output = armed(max_torque=0.06).compute([0.0, sign * math.radians(5.0), 0.0, 0.0])
    assert output.torque == pytest.approx(sign * 0.06)
    assert output.saturated


def test_disarmed_controller_commands_zero():
    controller = BalanceController(GAIN, 0.06)
    output = controller.compute([0.0, 0.05, 0.0, 0.0])
    assert output.torque == 0.0 and output.reason == 'disarmed'


def test_fall_latches_until_re_armed():
    controller = armed(fall_angle=FALL_ANGLE)
    assert controller.compute([0.0, math.radians(46.0), 0.0, 0.0]).reason == 'fallen'
    upright_again = [0.0, math.radians(1.0), 0.0, 0.0]
    assert controller.compute(upright_again).torque == 0.0  # still latched
    assert controller.fallen and not controller.armed
    controller.arm()
    assert controller.compute(upright_again).torque != 0.0


def test_non_finite_state_gives_zero():
    output = armed().compute([0.0, math.nan, 0.0, 0.0])
    assert output.torque == 0.0 and output.reason == 'state_not_finite'


def test_gap_bridge_holds_then_ramps_then_zeroes():
    bridge = GapBridge(hold=0.02, ramp=0.03)
    assert bridge.torque(0.0) == 0.0 and bridge.gone(0.0)  # nothing yet: zero
    bridge.feed(1.0, 0.04)
    assert bridge.torque(1.0) == 0.04 and bridge.torque(1.0199) == 0.04  # held
    assert bridge.torque(1.035) == pytest.approx(0.02)  # half-way down the ramp
    assert bridge.torque(1.05) == 0.0 and bridge.gone(1.05)
    assert bridge.torque(7.0) == 0.0
    bridge.feed(8.0, -0.01)  # a state again: bridged from the new torque
    assert bridge.torque(8.01) == -0.01 and not bridge.gone(8.01)


def test_gap_bridge_cut_sends_zero_at_once_and_without_ramp_cuts_at_the_hold():
    bridge = GapBridge(hold=0.02, ramp=0.03)
    bridge.feed(1.0, 0.04)
    bridge.cut()
    assert bridge.torque(1.001) == 0.0
    abrupt = GapBridge(hold=0.02, ramp=0.0)
    abrupt.feed(1.0, 0.04)
    assert abrupt.torque(1.0199) == 0.04 and abrupt.torque(1.0201) == 0.0


@pytest.mark.parametrize('hold, ramp', [(0.0, 0.03), (-1.0, 0.0), (0.02, -0.01)])
def test_gap_bridge_refuses_bad_bounds(hold, ramp):
    with pytest.raises(ValueError):
        GapBridge(hold, ramp)


def test_latency_histogram_percentiles_to_one_bin():
    histogram = LatencyHistogram(resolution=1e-5, limit=0.1)
    assert math.isnan(histogram.percentile(0.5))
    for index in range(1000):  # 0.1 ms ... 100 ms in 0.1 ms steps
        histogram.add((index + 1) * 1e-4)
    assert histogram.samples == 1000 and histogram.maximum == pytest.approx(0.1)
    assert histogram.percentile(0.5) == pytest.approx(0.05, abs=2e-5)
    assert histogram.percentile(0.99) == pytest.approx(0.099, abs=2e-5)
    histogram.add(3.0)  # beyond the last bin: reported as the maximum
    assert histogram.percentile(1.0) == 3.0
    histogram.add(-1e-3)  # a clock mismatch counts in the first bin, never crashes
    assert histogram.samples == 1002
