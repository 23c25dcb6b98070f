"""One writer per loop topic (balbot_model.topic_writers)."""

from balbot_model.topic_writers import writers_fault, writers_from_text, writers_text


def test_one_writer_or_none_is_no_fault():
    assert writers_fault('/state', []) is None
    assert writers_fault('/state', ['/kalman_node']) is None


def test_two_writers_are_a_fault_that_names_both_even_with_one_name():
    assert writers_fault('/joint_states', ['/sim_node', '/encoder_node']) == (
        '/joint_states has 2 writers (/encoder_node, /sim_node): the loop needs exactly one')
    assert '/sim_node x2' in writers_fault('/imu/data_raw', ['/sim_node', '/sim_node'])


def test_the_diagnostics_value_reads_back():
    assert writers_from_text(writers_text(['/b', '/a', '/a'])) == ['/a', '/a', '/b']
    assert writers_text([]) == 'none' and writers_from_text('none') == []
