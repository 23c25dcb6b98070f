"""bench/bench_loop.py's accounting: a sample is lost only if the chain provably never answered it."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
from bench_loop import ProbeRecords, analyse_round  # noqa: E402

# Sensor samples stamped 1..10: (stamp, write time, reception time, publication sequence number).
FIRST = [(k, k * 10, k * 10 + 1, k) for k in range(1, 11)]


def answer(stamp, sequence):
    return stamp, stamp * 10 + 5, stamp * 10 + 6, sequence


def counts(last):
    result = analyse_round(FIRST, last, rate=1e8)
    return result['lost_samples'], result['unknown_samples'], result['probe_missed_last']


def test_an_answer_missing_without_a_sequence_gap_is_lost():
    last = [answer(k, sequence) for sequence, k in enumerate([1, 2, 3, 4, 5, 6, 7, 9, 10], start=1)]
    assert counts(last) == (1, 0, 0)  # stamp 8: the chain sent nothing for it


def test_answers_the_probe_missed_are_unknown_not_lost():
    # Sequence numbers 4 and 5 never reached the probe: they can only be the answers to stamps 4 and 5.
    last = [answer(1, 1), answer(2, 2), answer(3, 3), answer(6, 6), answer(7, 7), answer(9, 8), answer(10, 9)]
    assert counts(last) == (1, 2, 2)


def test_a_bridged_output_does_not_bracket_a_probe_gap():
    # Sequence 3 is lqr_node's own output (its clock's stamp, no sample's): the gap after it may hold 3's answer.
    last = [answer(1, 1), answer(2, 2), (100, 27, 28, 3), answer(6, 6), answer(7, 7), answer(9, 8), answer(10, 9)]
    assert counts(last) == (1, 3, 2)


def test_a_gap_at_the_end_leaves_everything_after_the_last_answer_unknown():
    last = [answer(k, k) for k in range(1, 8)] + [(200, 80, 81, 9)]  # sequence 8 missed, then a bridged output
    assert counts(last) == (0, 3, 1)


def stamped(stamp_ns):
    """A message's CDR bytes as far as the probe reads them: encapsulation header, then header.stamp."""
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return b'\x00\x01\x00\x00' + sec.to_bytes(4, 'little', signed=True) + nanosec.to_bytes(4, 'little') + b'\x00' * 8


def info(written, sequence):
    return {'source_timestamp': written, 'received_timestamp': written + 1, 'publication_sequence_number': sequence}


def test_an_answer_taken_just_before_the_window_opens_still_answers_its_sample():
    # The probe drains its torque queue, the window opens, then it drains the sensor queue: the sample for
    # stamp 5 is taken inside the window, its answer (written after the sample) was taken before it opened.
    records = ProbeRecords()
    records.take('last', stamped(5_000), info(5_500, 1))
    records.open_window()
    records.take('first', stamped(5_000), info(5_000, 1))
    records.take('first', stamped(6_000), info(6_000, 2))
    records.take('last', stamped(6_000), info(6_500, 2))
    records.close_window()
    records.take('first', stamped(7_000), info(7_000, 3))  # after the window: not a sample of it
    records.take('last', stamped(7_000), info(7_500, 3))
    records.stop()
    records.take('last', stamped(8_000), info(8_500, 4))
    assert [stamp for stamp, *_ in records.samples['first']] == [5_000, 6_000]
    assert [stamp for stamp, *_ in records.samples['last']] == [5_000, 6_000, 7_000]
    assert records.counts == {'first': 3, 'last': 4}
    result = analyse_round(records.samples['first'], records.samples['last'], rate=1e6)
    assert (result['lost_samples'], result['unknown_samples'], result['last_without_first']) == (0, 0, 0)
