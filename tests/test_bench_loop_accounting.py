"""bench/bench_loop.py's accounting: a sample is lost only if the chain provably never answered it."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
from bench_loop import analyse_round  # noqa: E402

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
