"""A write the disk does not take: the bag is closed with what its file held, and says so in one line.

Real errors where it matters: a child process writes under a file-size limit (RLIMIT_FSIZE, SIGXFSZ ignored),
so its writes fail with EFBIG exactly as on a full disk with ENOSPC, and closing has exactly the room the test
gives it. The errno wording and the Recording's reaction use an OSError raised in place of rosbags' write.
"""

import errno
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from balbot_analysis.bag_io import TYPESTORE, BagWriteError, BagWriter, read_bag, recover
from balbot_analysis.recording import Recording

T = TYPESTORE.types
TOPIC = '/camera'
IMAGE_BYTES = 20_000
def image(i):
    stamp = T['builtin_interfaces/msg/Time'](1000 + i, 0)
    return T['sensor_msgs/msg/Image'](T['std_msgs/msg/Header'](stamp, ''), 1, IMAGE_BYTES, 'mono8', 0, IMAGE_BYTES,
                                      np.zeros(IMAGE_BYTES, np.uint8))


def write_images(bag, first, count, flush_every=3):
    for i in range(first, first + count):
        bag.write_message(TOPIC, (1000 + i) * 1_000_000_000, image(i))
        if flush_every and i % flush_every == flush_every - 1:
            bag.flush()


def run_limited(path, storage, room, then='write on'):
    """In a child: six images flushed in two chunks of three, then a limit: the file may grow by ``room`` bytes.

    Then it writes on, flushing every three, until the bag refuses (or, ``then='close'``, writes three and
    closes). Returns the BagWriteError's message and kept count.
    """
    script = f'''
import json, resource, signal, sys
from pathlib import Path
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_bag_write_errors import BagWriteError, BagWriter, TOPIC, write_images
path, storage, room, then = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
bag = BagWriter(path, storage)
bag.add_topic(TOPIC, 'sensor_msgs/msg/Image')
write_images(bag, 0, 6)
size = (path / (path.name + ('.mcap' if storage == 'mcap' else '.db3'))).stat().st_size
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (size + room, resource.RLIM_INFINITY))
try:
    if then == 'close':
        write_images(bag, 6, 3, flush_every=0)
        bag.close()
    else:
        write_images(bag, 6, 1000)
    print(json.dumps({{'message': 'no error'}}))
except BagWriteError as error:
    print(json.dumps({{'message': str(error), 'kept': error.kept}}))
'''
    done = subprocess.run([sys.executable, '-c', script, str(path), storage, str(room), then], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and done.stderr == '', done.stderr
    return json.loads(done.stdout)


def stamps(path):
    return [m.header.stamp.sec - 1000 for m in read_bag(path).topics[TOPIC].messages]


def metadata_count(path):
    return yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['message_count']


def test_mcap_with_room_for_its_summary_is_closed_with_every_chunk_that_fit(tmp_path):
    path = tmp_path / 'bag'
    # 100 kB: the third chunk (60 kB) fits, the fourth is cut off half-way, which leaves room for the summary.
    result = run_limited(path, 'mcap', 100_000)
    assert result['message'] == (f'{path}: cannot write the bag: file too large (EFBIG); '
                                 'closed it with the 9 messages it held by then (3 of 12 lost)')
    assert result['kept'] == 9
    assert stamps(path) == list(range(9)) and metadata_count(path) == 9
    assert read_bag(path).closed_cleanly
    assert sorted(p.name for p in path.iterdir()) == ['bag.mcap', 'metadata.yaml']


def test_mcap_without_room_for_its_summary_is_closed_without_it(tmp_path):
    path = tmp_path / 'bag'
    result = run_limited(path, 'mcap', 60)  # the 50-byte footer without summary fits, the summary does not
    assert result['message'].endswith('closed it with the 6 messages it held by then (3 of 9 lost), without the '
                                      'index it had no room for')
    assert stamps(path) == list(range(6)) and metadata_count(path) == 6
    assert read_bag(path).closed_cleanly


def test_mcap_without_room_even_for_a_footer_is_left_as_a_killed_recorder_leaves_it(tmp_path):
    path = tmp_path / 'bag'
    result = run_limited(path, 'mcap', 20)
    assert result['message'].endswith('it keeps the 6 messages it held by then (3 of 9 lost) but could not be '
                                      'closed (file too large (EFBIG)): read_bag reads it, recover copies it into a '
                                      'complete bag')
    assert sorted(p.name for p in path.iterdir()) == ['bag.mcap']  # cut after its last whole chunk
    assert stamps(path) == list(range(6)) and not read_bag(path).closed_cleanly
    assert recover(path, tmp_path / 'recovered') == 6


def test_mcap_that_fills_up_at_close_keeps_what_was_flushed(tmp_path):
    path = tmp_path / 'bag'
    result = run_limited(path, 'mcap', 30_000, then='close')  # the last, unflushed chunk (60 kB) does not fit
    assert result['message'].endswith('closed it with the 6 messages it held by then (3 of 9 lost)')
    assert stamps(path) == list(range(6)) and metadata_count(path) == 6


@pytest.mark.parametrize('room', [200_000, 0])
def test_sqlite_is_closed_at_its_last_commit(tmp_path, room):
    path = tmp_path / 'bag'
    result = run_limited(path, 'sqlite3', room)
    kept = result['kept']
    assert f'{path}: cannot write the bag: disk I/O error (SQLITE_IOERR_WRITE); closed it with the {kept} ' \
           'messages it held by then' in result['message']
    assert kept >= 6 and kept % 3 == 0  # whole commits only
    assert stamps(path) == list(range(kept)) and metadata_count(path) == kept


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize(
    ('code', 'reason'),
    [
        (errno.ENOSPC, 'no space left on device (ENOSPC)'),
        (errno.EDQUOT, 'disk quota exceeded (EDQUOT)'),
        (errno.EIO, 'input/output error (EIO)'),
    ],
)
def test_every_oserror_is_treated_alike(tmp_path, storage, code, reason):
    path = tmp_path / 'bag'
    bag = BagWriter(path, storage)
    bag.add_topic(TOPIC, 'sensor_msgs/msg/Image')
    write_images(bag, 0, 4)  # three flushed, one not yet

    def refuse(*args):
        raise OSError(code, 'refused')

    bag._writer.write = refuse
    with pytest.raises(BagWriteError) as raised:
        write_images(bag, 4, 1)
    assert str(raised.value) == (f'{path}: cannot write the bag: {reason}; '
                                 'closed it with the 3 messages it held by then (2 of 5 lost)')
    assert bag.failure is raised.value and bag.counts == {TOPIC: 3}
    assert stamps(path) == [0, 1, 2] and metadata_count(path) == 3
    bag.close()  # closed already: nothing to do


def test_a_recording_stops_once_at_the_first_failed_write(tmp_path):
    failures = []
    recording = Recording(tmp_path / 'bag', topics=[TOPIC], on_failure=failures.append)
    assert recording.consider(TOPIC, ['sensor_msgs/msg/Image'])
    assert recording.start(TOPIC, 'sensor_msgs/msg/Image', [])
    write = recording.writer_for(TOPIC)
    for i in range(3):
        write((1000 + i) * 1_000_000_000, TYPESTORE.serialize_cdr(image(i), 'sensor_msgs/msg/Image'))
    recording.flush()
    refused = []

    def refuse(*args):
        refused.append(args)
        raise OSError(errno.ENOSPC, 'No space left on device')

    recording.writer._writer.write = refuse
    write = recording.writer_for(TOPIC)  # binds rosbags' write anew
    for i in range(3, 6):  # the first fails, the others are not tried
        write((1000 + i) * 1_000_000_000, TYPESTORE.serialize_cdr(image(i), 'sensor_msgs/msg/Image'))
    recording.flush()
    recording.close()

    assert len(refused) == 1
    assert failures == [recording.failure]
    assert 'no space left on device (ENOSPC); closed it with the 3 messages' in recording.failure
    assert recording.health.fault == recording.failure
    assert not recording.consider('/imu/data_raw', ['sensor_msgs/msg/Imu'])
    assert stamps(tmp_path / 'bag') == [0, 1, 2]
