"""recorder_node as a separate process: what the probe publishes is what the bag holds."""

import resource
import signal
import subprocess
import time

import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import Image, Imu, JointState

from balbot_analysis.bag_io import read_bag, recover
from balbot_node.client import wait_until
from harness import wait_for_count, wait_for_status, watch_diagnostics

RECORDER = 'balbot_analysis.recorder_node'
# Deeper than any burst a test sends: a writer's keep-last history would drop what a stalled recorder has not
# yet acknowledged.
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def known_imu(i):
    message = Imu()
    message.header.stamp.sec, message.header.stamp.nanosec = 1000 + i, 1000 * i
    message.header.frame_id = 'imu_link'
    message.angular_velocity.y = 0.001 * i
    message.linear_acceleration.z = 9.81 + 1e-6 * i
    message.orientation_covariance[0] = -1.0
    message.angular_velocity_covariance[4] = float(i)
    return message


def publish_known(probe, topic, count, qos=RELIABLE, period=0.002):
    publisher = probe.node.create_publisher(Imu, topic, qos)
    wait_until(lambda: publisher.get_subscription_count() >= 1, 20.0, f'recorder subscribed to {topic}')
    for i in range(count):
        publisher.publish(known_imu(i))
        time.sleep(period)
    return publisher


def start_recorder(nodes, output, **params):
    return nodes(RECORDER, params={'output': str(output), **params})


def wait_until_flushed(probe, topic, count):
    """Until recorder_node's diagnostics say ``count`` messages of ``topic`` are flushed to the bag."""
    wait_for_count(probe, 'recorder', f'messages/{topic}', count, 30.0)  # counted at each flush: on disk


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_reads_back_with_rosbags_all_messages_intact(nodes, probe, tmp_path, storage):
    output = tmp_path / 'bag'
    watch_diagnostics(probe)
    recorder = start_recorder(nodes, output, storage=storage, discovery_period=0.2)
    publisher = publish_known(probe, 'imu/data_raw', 300)
    type_hash = str(probe.node.get_publishers_info_by_topic('/imu/data_raw')[0].topic_type_hash)
    wait_until_flushed(probe, 'imu/data_raw', 300)
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    probe.node.destroy_publisher(publisher)

    with AnyReader([output]) as reader:
        connections = [c for c in reader.connections if c.topic == '/imu/data_raw']
        assert len(connections) == 1 and connections[0].msgtype == 'sensor_msgs/msg/Imu'
        messages = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=connections)]
    assert len(messages) == 300
    for i, message in enumerate(messages):
        expected = known_imu(i)
        assert (message.header.stamp.sec, message.header.stamp.nanosec) == (1000 + i, 1000 * i)
        assert message.header.frame_id == 'imu_link'
        assert message.angular_velocity.y == expected.angular_velocity.y
        assert message.linear_acceleration.z == expected.linear_acceleration.z
        assert list(message.orientation_covariance) == list(expected.orientation_covariance)
        assert list(message.angular_velocity_covariance) == list(expected.angular_velocity_covariance)

    # What ros2 bag info/play, Foxglove and PlotJuggler read: cdr, the publisher's QoS, Jazzy's type hash.
    metadata = yaml.safe_load((output / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['storage_identifier'] == storage and metadata['version'] == 9
    assert isinstance(metadata['custom_data'], dict)
    topics = {t['topic_metadata']['name']: t for t in metadata['topics_with_message_count']}
    imu = topics['/imu/data_raw']
    assert imu['message_count'] == 300
    assert imu['topic_metadata']['serialization_format'] == 'cdr'
    assert imu['topic_metadata']['type_description_hash'] == type_hash
    (offered,) = imu['topic_metadata']['offered_qos_profiles']
    assert offered['reliability'] == 'reliable' and offered['durability'] == 'volatile'
    assert all(t['topic_metadata']['offered_qos_profiles'] for t in topics.values())


def test_topics_that_appear_later_are_recorded_best_effort_too(nodes, probe, tmp_path):
    output = tmp_path / 'bag'
    watch_diagnostics(probe)
    recorder = start_recorder(nodes, output, discovery_period=0.2)
    # Its first diagnostics come a second into its spin: by then it has looked at the graph five times, before
    # joint_states exists.
    wait_for_status(probe, 'recorder', lambda status: True, timeout=30.0, what='the recorder spinning')
    joints = probe.node.create_publisher(JointState, 'joint_states', qos_profile_sensor_data)
    wait_until(lambda: joints.get_subscription_count() >= 1, 20.0, 'recorder subscribed to joint_states')
    for i in range(50):
        joints.publish(JointState(name=['left_wheel_joint', 'right_wheel_joint'], position=[0.01 * i, -0.01 * i]))
        time.sleep(0.005)
    wait_until_flushed(probe, 'joint_states', 45)
    assert recorder.stop(signal.SIGTERM) == 0, recorder.output()
    bag = read_bag(output)
    assert bag.closed_cleanly
    received = bag.topics['/joint_states'].messages
    # Best effort over localhost loses nothing at this rate; allow a stray drop, never a wrong value.
    assert len(received) >= 45
    assert all(m.position[0] == pytest.approx(-m.position[1]) for m in received)
    assert bag.topics['/joint_states'].offered_qos_profiles[0].reliability.name == 'BEST_EFFORT'


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_killed_recorder_bag_reads_back_up_to_the_last_flush(nodes, probe, tmp_path, storage):
    output = tmp_path / 'bag'
    watch_diagnostics(probe)
    recorder = start_recorder(nodes, output, storage=storage, flush_period=0.2, discovery_period=0.2)
    publish_known(probe, 'imu/data_raw', 400, period=0.005)
    wait_until_flushed(probe, 'imu/data_raw', 400)
    recorder.kill()
    assert not (output / 'metadata.yaml').exists()

    bag = read_bag(output)
    assert not bag.closed_cleanly
    messages = bag.topics['/imu/data_raw'].messages
    assert len(messages) == 400
    assert [m.header.stamp.sec for m in messages] == [1000 + i for i in range(400)]

    repaired = tmp_path / 'repaired'
    assert recover(output, repaired) == bag.message_count
    with AnyReader([repaired]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == '/imu/data_raw') == 400


def test_killed_mid_stream_keeps_a_clean_prefix(nodes, probe, tmp_path):
    output = tmp_path / 'bag'
    recorder = start_recorder(nodes, output, flush_period=0.1, discovery_period=0.2)
    publisher = probe.node.create_publisher(Imu, 'imu/data_raw', RELIABLE)
    wait_until(lambda: publisher.get_subscription_count() >= 1, 20.0, 'recorder subscribed')
    for i in range(600):
        publisher.publish(known_imu(i))
        if i == 400:
            recorder.kill()  # while messages are still arriving
        time.sleep(0.002)
    messages = read_bag(output).topics['/imu/data_raw'].messages
    assert 0 < len(messages) <= 401
    assert [m.header.stamp.sec for m in messages] == [1000 + i for i in range(len(messages))]


def test_existing_output_is_refused_and_left_alone(nodes, tmp_path):
    output = tmp_path / 'bag'
    output.mkdir()
    (output / 'precious.txt').write_text('keep me')
    recorder = start_recorder(nodes, output)
    recorder.process.wait(timeout=20)
    assert recorder.process.returncode == 1
    assert 'exists already' in recorder.output() and str(output) in recorder.output()
    assert sorted(p.name for p in output.iterdir()) == ['precious.txt']
    assert (output / 'precious.txt').read_text() == 'keep me'


@pytest.mark.parametrize(
    ('params', 'message'),
    [({'storage': 'rosbag1'}, 'storage must be one of'), ({'flush_period': -1.0}, 'flush_period must be')],
)
def test_bad_parameters_are_refused_at_start(nodes, tmp_path, params, message):
    recorder = start_recorder(nodes, tmp_path / 'bag', **params)
    recorder.process.wait(timeout=20)
    assert recorder.process.returncode == 1
    assert message in recorder.output()
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize(
    ('content', 'named'),
    [
        (None, 'file'),  # missing
        ('output: [\n', 'file'),  # not a parameter file
        ('/**:\n  ros__parameters:\n    flush_period: fast\n', 'flush_period'),  # a value of the wrong type
    ],
)
def test_bad_params_file_is_one_line_and_exit_code_1(nodes, tmp_path, content, named):
    params_file = tmp_path / 'recorder.yaml'
    if content is not None:
        params_file.write_text(content)
    recorder = nodes(RECORDER, params={'output': str(tmp_path / 'bag')}, params_file=params_file)
    recorder.process.wait(timeout=20)
    assert recorder.process.returncode == 1
    lines = recorder.output().strip().splitlines()
    assert len(lines) == 1, lines
    assert 'Traceback' not in lines[0] and (str(params_file) if named == 'file' else named) in lines[0]
    assert not (tmp_path / 'bag').exists()


#: Room on the full "disk" [bytes]: about 40 of the 100 kB images below.
DISK_SIZE = 4 * 2**20


@pytest.fixture
def small_tmpfs(tmp_path):
    """A real 4 MiB file system, mounted for the test (needs root or CAP_SYS_ADMIN, else the test is skipped)."""
    mount_point = tmp_path / 'disk'
    mount_point.mkdir()
    mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={DISK_SIZE}', 'tmpfs', str(mount_point)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {mounted.stderr.strip()}')
    yield mount_point
    subprocess.run(['umount', '-l', str(mount_point)], check=False)


def limit_file_size():
    """In the recorder's process: no file may grow past DISK_SIZE. A write beyond fails with EFBIG, as one on a
    full disk fails with ENOSPC (the same OSError path); SIGXFSZ, which would kill the process, is ignored."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (DISK_SIZE, resource.RLIM_INFINITY))


def big_image(i):
    message = Image(height=1, width=100_000, encoding='mono8', step=100_000, data=bytes(100_000))
    message.header.stamp.sec = 1000 + i
    return message


@pytest.mark.parametrize(
    ('storage', 'disk', 'reason'),
    [
        ('mcap', 'tmpfs', 'no space left on device (ENOSPC)'),
        ('mcap', 'file_size_limit', 'file too large (EFBIG)'),
        ('sqlite3', 'tmpfs', 'database or disk is full (SQLITE_FULL)'),
        ('sqlite3', 'file_size_limit', 'disk I/O error (SQLITE_IOERR_WRITE)'),
    ],
)
def test_a_full_disk_closes_the_bag_with_what_it_holds_and_exits_1(
    nodes, probe, tmp_path, request, monkeypatch, storage, disk, reason
):
    if disk == 'tmpfs':
        output = request.getfixturevalue('small_tmpfs') / 'bag'
        recorder = start_recorder(nodes, output, storage=storage, topics=['camera'], flush_period=0.1,
                                  discovery_period=0.2)
    else:
        output = tmp_path / 'bag'
        with monkeypatch.context() as patch:  # NodeProcess's Popen, with the limit set in the child
            popen = subprocess.Popen
            patch.setattr(subprocess, 'Popen', lambda *a, **k: popen(*a, preexec_fn=limit_file_size, **k))
            recorder = start_recorder(nodes, output, storage=storage, topics=['camera'], flush_period=0.1,
                                      discovery_period=0.2)
    publisher = probe.node.create_publisher(Image, 'camera', RELIABLE)
    wait_until(lambda: publisher.get_subscription_count() >= 1, 20.0, 'recorder subscribed to camera')
    sent = 0
    while recorder.alive() and sent < 200:  # 20 MB: five times the room
        publisher.publish(big_image(sent))
        sent += 1
        time.sleep(0.02)
    recorder.process.wait(timeout=20)
    output_text = recorder.output()

    assert recorder.process.returncode == 1, output_text
    assert 'Traceback' not in output_text and '[FATAL]' not in output_text, output_text
    errors = [line for line in output_text.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1, output_text
    assert f'{output}: cannot write the bag: {reason}; closed it with the ' in errors[0], errors[0]

    # Closed, with metadata for what its file holds: a clean prefix of what was sent.
    with AnyReader([output]) as reader:
        (connection,) = reader.connections
        stamps = [reader.deserialize(raw, connection.msgtype).header.stamp.sec
                  for _, _, raw in reader.messages(connections=[connection])]
    assert 0 < len(stamps) < sent
    assert stamps == [1000 + i for i in range(len(stamps))]
    assert f'the {len(stamps)} messages it held by then' in errors[0]
    metadata = yaml.safe_load((output / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['message_count'] == len(stamps) == connection.msgcount
    assert read_bag(output).closed_cleanly
