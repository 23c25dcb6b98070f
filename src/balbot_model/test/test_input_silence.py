"""balbot_model.input_silence: a stopped input is named within a quarter of max_gap of exceeding it."""

from balbot_model.input_silence import InputSilence


def test_an_input_that_stops_is_lost_at_the_first_check_past_max_gap_and_back_when_it_returns():
    silence = InputSilence(['imu/data_raw', 'joint_states'], max_gap=0.25, started=0.0)
    for k in range(20):
        silence.heard('imu/data_raw', k * 0.005)
        silence.heard('joint_states', k * 0.005)
    last = 19 * 0.005
    assert silence.check(last + 0.25) == ([], [])  # not beyond max_gap yet
    silence.heard('joint_states', last + 0.25)
    # Checked every max_gap / 4: the first check beyond max_gap names it.
    assert silence.check(last + 0.25 + 0.0625) == (['imu/data_raw'], [])
    assert silence.lost() == ['imu/data_raw'] and silence.awaited() == []
    assert silence.describe('imu/data_raw', last + 0.3125) == 'no imu/data_raw for 0.31 s'
    assert silence.check(last + 0.4) == ([], [])  # said once
    silence.heard('imu/data_raw', last + 0.45)
    assert silence.check(last + 0.46) == ([], ['imu/data_raw'])
    assert silence.lost() == []


def test_an_input_never_heard_is_awaited_not_lost():
    silence = InputSilence(['imu/data_raw'], max_gap=0.25, started=10.0)
    assert silence.check(10.2) == ([], [])
    assert silence.check(10.3) == (['imu/data_raw'], [])
    assert silence.awaited() == ['imu/data_raw'] and silence.lost() == []
    assert silence.describe('imu/data_raw', 10.3) == 'no imu/data_raw since start-up'
