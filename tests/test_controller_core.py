"""The balance law: saturation, fall latch, arming, and the state watchdog."""

import math

import numpy as np
import pytest

from balbot_controller.balance_controller import BalanceController
from balbot_controller.watchdog import Watchdog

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


def test_watchdog_staleness():
    watchdog = Watchdog(timeout=0.01)
    assert watchdog.expired(0.0)  # nothing yet
    watchdog.feed(1.0)
    assert not watchdog.expired(1.009)
    assert watchdog.expired(1.011)
