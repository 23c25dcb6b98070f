"""The identification excitation: a bounded PRBS over its band, for its duration, then nothing."""

import numpy as np
import pytest

from balbot_controller.balance_controller import BalanceController
from balbot_controller.excitation import Excitation, bit_time_for_band

PERIOD = 0.005  # s, the controller's


def samples(excitation, seconds, start=100.0):
    excitation.begin(start)
    return np.array([excitation.value(start + k * PERIOD) for k in range(round(seconds / PERIOD))])


def test_it_is_plus_or_minus_its_amplitude_switching_on_its_bit_clock():
    excitation = Excitation(0.02, band=10.0, duration=20.0)
    values = samples(excitation, 19.0)
    assert set(np.round(values, 12)) == {-0.02, 0.02}
    switches = np.flatnonzero(np.diff(values)) + 1
    assert np.all(np.diff(switches * PERIOD) >= bit_time_for_band(10.0) - PERIOD)  # never faster than a bit
    assert abs(values.mean()) < 0.1 * 0.02  # a maximum-length sequence is balanced to one bit


def test_its_power_is_flat_within_3_db_up_to_its_band_and_falls_beyond():
    values = samples(Excitation(1.0, band=10.0, duration=300.0), 290.0)
    frequencies = np.fft.rfftfreq(values.size, PERIOD)
    power = np.abs(np.fft.rfft(values)) ** 2

    def mean_power(low, high):
        return power[(frequencies >= low) & (frequencies < high)].mean()

    low = mean_power(0.2, 2.0)
    assert mean_power(8.0, 10.0) > low / 2 ** 1.05  # within 3 dB (and a little for the estimate) at the band
    assert mean_power(20.0, 25.0) < low / 10  # around the first null at 1 / bit time = 22.6 Hz


def test_it_ends_after_its_duration_and_gives_zero_before_and_after():
    excitation = Excitation(0.02, band=10.0, duration=2.0)
    assert excitation.value(5.0) == 0.0 and not excitation.running
    excitation.begin(10.0)
    assert excitation.value(11.99) != 0.0
    assert excitation.value(12.0) == 0.0 and not excitation.running
    assert excitation.value(12.5) == 0.0


def test_a_seed_chooses_the_stretch_and_the_same_seed_repeats_it():
    first, again, other = (samples(Excitation(0.02, 10.0, 10.0, seed=seed), 9.0) for seed in (3, 3, 4))
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize('amplitude, band, duration', [
    (0.0, 10.0, 1.0), (-0.01, 10.0, 1.0), (float('nan'), 10.0, 1.0), (0.01, 0.0, 1.0), (0.01, float('inf'), 1.0),
    (0.01, 10.0, 0.0), (0.01, 10.0, float('inf')),
])
def test_a_meaningless_setting_is_refused(amplitude, band, duration):
    with pytest.raises(ValueError, match='excitation'):
        Excitation(amplitude, band, duration)


def test_the_controller_adds_it_before_its_saturation():
    controller = BalanceController([0.0, -1.0, 0.0, 0.0], max_torque=0.05)
    controller.arm()
    assert controller.compute([0.0, 0.01, 0.0, 0.0], added=0.02).torque == pytest.approx(0.03)
    saturated = controller.compute([0.0, 0.04, 0.0, 0.0], added=0.02)
    assert saturated.torque == pytest.approx(0.05) and saturated.saturated
