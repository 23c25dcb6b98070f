"""rosbag2 writing and reading through the rosbags library (no rclpy).

:class:`BagWriter` writes rosbag2 version 9 bags, MCAP by default or sqlite3,
from raw CDR bytes (what an rclpy ``raw=True`` subscription hands over) or
from rosbags message objects. It never overwrites: an existing output path
is an error.

A recorder can be killed. rosbags writes ``metadata.yaml`` and the MCAP
summary and footer only in :meth:`BagWriter.close`, and keeps the current
MCAP chunk (up to 1 MiB) or sqlite3 transaction in memory until then.
:meth:`BagWriter.flush` therefore pushes everything written so far to disk
(closes the MCAP chunk, or commits the sqlite3 transaction), and
:func:`read_bag` reads a bag that was never closed: a bag directory without
``metadata.yaml`` holding one storage file. rosbags refuses an MCAP file
without footer, so such a file is read from a copy cut after its last
complete record and closed with an empty footer (what ``mcap recover``
does); the original is never modified. :func:`recover` turns such a bag
into a proper one for ``ros2 bag``, Foxglove or PlotJuggler.
"""

import os
import shutil
import sqlite3
import struct
import tempfile
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

#: The message definitions bags are written with: ROS 2 Jazzy's.
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
STORAGE_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_MCAP_DATA_END, _MCAP_FOOTER = 0x0F, 0x02
_INFINITE_NS = 2**63 - 1


class BagError(Exception):
    """A bag cannot be written or read; the message names the bag and the reason."""


def qos_profile(
    reliability='reliable',
    durability='volatile',
    history='keep_last',
    depth=0,
    deadline_ns=_INFINITE_NS,
    lifespan_ns=_INFINITE_NS,
    liveliness='automatic',
    lease_ns=_INFINITE_NS,
):
    """A rosbags QoS profile for a topic's ``offered_qos_profiles`` metadata.

    Policy names are rclpy's, lower case (``'best_effort'``, ``'transient_local'``,
    ...). Durations are in ns; ``2**63 - 1`` is infinite, written as rosbag2
    writes it (sec 9223372036, nsec 854775807).
    """

    def duration(ns):
        sec, nsec = divmod(min(int(ns), _INFINITE_NS), 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(
        history=QosHistory[history.upper()],
        depth=int(depth),
        reliability=QosReliability[reliability.upper()],
        durability=QosDurability[durability.upper()],
        deadline=duration(deadline_ns),
        lifespan=duration(lifespan_ns),
        liveliness=QosLiveliness[liveliness.upper()],
        liveliness_lease_duration=duration(lease_ns),
        avoid_ros_namespace_conventions=False,
    )


class BagWriter:
    """A rosbag2 bag being written; use as a context manager or call :meth:`close`.

    :param path: bag directory to create; it must not exist.
    :param storage: ``'mcap'`` (default) or ``'sqlite3'``.
    """

    def __init__(self, path, storage='mcap'):
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f"storage must be one of {sorted(STORAGES)}, got '{storage}'")
        if self.path.exists():
            raise BagError(f'{self.path} exists already; choose another output path (nothing was overwritten)')
        self.storage = storage
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        try:
            self._writer.open()
        except Exception as error:
            raise BagError(f'{self.path}: cannot create bag: {error}') from error
        # rosbags writes an empty custom_data as null; rosbag2 decodes it as a map.
        self._writer.set_custom_data('writer', 'balbot_analysis')
        self._connections = {}
        self.counts = {}

    def add_topic(self, topic, msgtype, offered_qos_profiles=()):
        """Register ``topic`` with its type (e.g. ``'sensor_msgs/msg/Imu'``)."""
        if msgtype not in TYPESTORE.types:
            raise BagError(f"{topic}: message type '{msgtype}' is not in the ROS 2 Jazzy typestore")
        if topic in self._connections:
            raise BagError(f'{topic}: added twice')
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=list(offered_qos_profiles)
        )
        self.counts[topic] = 0

    def has_topic(self, topic):
        return topic in self._connections

    def write(self, topic, log_time_ns, raw):
        """Write one CDR-serialized message with its log time [ns since epoch]."""
        self._writer.write(self._connections[topic], int(log_time_ns), raw)
        self.counts[topic] += 1

    def writer_for(self, topic):
        """``write(log_time_ns, raw)`` for one topic: :meth:`write` with its lookups done once.

        The recorder's per-message path (one dictionary look-up less than :meth:`write`);
        ``log_time_ns`` must be an int [ns since epoch]. The record itself is rosbags' to write.
        """
        connection = self._connections[topic]
        write = self._writer.write
        counts = self.counts

        def write_topic(log_time_ns, raw):
            write(connection, log_time_ns, raw)
            counts[topic] += 1

        return write_topic

    def write_message(self, topic, log_time_ns, message):
        """Serialize a rosbags message object and write it."""
        msgtype = self._connections[topic].msgtype
        self.write(topic, log_time_ns, TYPESTORE.serialize_cdr(message, msgtype))

    def flush(self):
        """Make everything written so far readable after a crash.

        rosbags 0.11 has no public flush, so this reaches into its storage
        objects: the MCAP writer's pending chunk is closed and the file
        synced; the sqlite3 writer's open transaction is committed.
        """
        storage = self._writer.storage
        if storage is None:
            return
        if self.storage == 'mcap':
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
        else:
            storage.conn.commit()

    def close(self):
        """Write the summary and ``metadata.yaml``; the bag is complete."""
        if self._writer.storage is not None:
            self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass
class TopicData:
    """All messages of one topic, in log-time order.

    :param log_times: the recorder's receive times [ns since epoch].
    :param messages: deserialized rosbags message objects.
    """

    name: str
    msgtype: str
    offered_qos_profiles: list
    log_times: np.ndarray
    messages: list = field(repr=False)


@dataclass
class Bag:
    """A bag read into memory: ``topics`` maps the bag's topic names to :class:`TopicData`."""

    path: Path
    storage: str
    closed_cleanly: bool
    topics: dict

    @property
    def message_count(self):
        return sum(len(t.messages) for t in self.topics.values())

    @property
    def start_ns(self):
        return min(int(t.log_times[0]) for t in self.topics.values() if len(t.log_times))

    def topic(self, name, namespace='/'):
        """The topic ``name`` (relative names resolve against ``namespace``), or None."""
        return self.topics.get(resolve(name, namespace))


def resolve(name, namespace='/'):
    """Absolute topic name, as ``ros2 bag record`` stores it."""
    if name.startswith('/'):
        return name
    return '/' + '/'.join(part for part in (namespace.strip('/'), name) if part)


def read_bag(path, topics=None, namespace='/'):
    """Read a rosbag2 bag (directory, ``.mcap`` or ``.db3``; closed or not).

    :param topics: names to read (relative ones resolve against
        ``namespace``); None reads all.
    :raises BagError: no bag there, unreadable or corrupt, or no messages.
    """
    path = Path(path)
    wanted = None if topics is None else {resolve(t, namespace) for t in topics}
    with ExitStack() as stack:
        source, storage, closed = _readable_source(path, stack)
        try:
            with AnyReader([source], default_typestore=TYPESTORE) as reader:
                available = sorted({c.topic for c in reader.connections})
                if wanted is not None and not wanted & set(available):
                    raise BagError(f'{path}: missing topic {sorted(wanted)}; the bag has {available or "no topics"}')
                connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
                collected = {}
                for connection in connections:
                    collected.setdefault(connection.topic, (connection, [], []))
                for connection, log_time, raw in reader.messages(connections=connections):
                    _, times, messages = collected[connection.topic]
                    times.append(log_time)
                    messages.append(reader.deserialize(raw, connection.msgtype))
        except BagError:
            raise
        except Exception as error:
            reason = ' '.join(str(error).split())  # one line, even for multi-line YAML errors
            raise BagError(f'{path}: cannot read bag ({type(error).__name__}: {reason})') from error
    data = {
        topic: TopicData(
            name=topic,
            msgtype=connection.msgtype,
            offered_qos_profiles=list(getattr(connection.ext, 'offered_qos_profiles', [])),
            log_times=np.asarray(times, dtype=np.int64),
            messages=messages,
        )
        for topic, (connection, times, messages) in collected.items()
    }
    bag = Bag(path=path, storage=storage, closed_cleanly=closed, topics=data)
    if bag.message_count == 0:
        what = 'holds no messages' if wanted is None else f'holds no messages on {sorted(wanted)}'
        raise BagError(f'{path}: the bag {what} (topics: {available or "none"})')
    return bag


def recover(path, output):
    """Copy a bag, closed or not, into a new complete bag at ``output``.

    Like ``ros2 bag reindex``, for a recording whose recorder was killed:
    everything up to its last flush is kept, with topic types and QoS.
    """
    if Path(output).exists():
        raise BagError(f'{output} exists already; choose another output path (nothing was overwritten)')
    bag = read_bag(path)
    with BagWriter(output, storage=bag.storage) as writer:
        for topic in bag.topics.values():
            writer.add_topic(topic.name, topic.msgtype, topic.offered_qos_profiles)
        merged = sorted((int(t), topic.name, i) for topic in bag.topics.values() for i, t in enumerate(topic.log_times))
        for log_time, name, index in merged:
            writer.write_message(name, log_time, bag.topics[name].messages[index])
    return bag.message_count


def _readable_source(path, stack):
    """(path rosbags can open, storage name, closed cleanly?) for a bag."""
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    if path.is_dir():
        if (path / 'metadata.yaml').is_file():
            return path, _storage_from_metadata(path), True
        files = [p for p in sorted(path.iterdir()) if p.suffix in STORAGE_SUFFIXES]
        if len(files) != 1:
            found = ', '.join(p.name for p in path.iterdir()) or 'nothing'
            raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml and not one .mcap/.db3 file; found {found})')
        path = files[0]
    if path.suffix not in STORAGE_SUFFIXES:
        raise BagError(f"{path}: not a rosbag2 storage file (expected a bag directory, '.mcap' or '.db3')")
    storage = STORAGE_SUFFIXES[path.suffix]
    workdir = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix='balbot-bag-')))
    if storage == 'mcap':
        if _mcap_has_footer(path):
            return path, storage, path.parent.joinpath('metadata.yaml').is_file()
        repaired = workdir / path.name
        _copy_mcap_closed(path, repaired)
        return repaired, storage, False
    return _sqlite_rolled_back(path, workdir), storage, path.parent.joinpath('metadata.yaml').is_file()


def _storage_from_metadata(path):
    text = (path / 'metadata.yaml').read_text(errors='replace')
    return 'sqlite3' if 'storage_identifier: sqlite3' in text else 'mcap'


def _mcap_has_footer(path):
    with path.open('rb') as stream:
        if stream.read(8) != _MCAP_MAGIC:
            raise BagError(f'{path}: not an MCAP file (bad magic)')
        stream.seek(0, os.SEEK_END)
        if stream.tell() < 8 + 37:
            return False
        stream.seek(-8, os.SEEK_END)
        return stream.read(8) == _MCAP_MAGIC


def _copy_mcap_closed(source, target):
    """Copy the complete records of an unclosed MCAP file and close it.

    An MCAP file is the magic and then records ``opcode:u8 length:u64
    body``; a crash cuts the last one short. The copy ends after the last
    complete record with a DataEnd record and a footer without summary,
    which readers then scan linearly.
    """
    size = source.stat().st_size
    end = len(_MCAP_MAGIC)
    with source.open('rb') as stream:
        stream.seek(end)
        while end + 9 <= size:
            opcode_and_length = stream.read(9)
            (length,) = struct.unpack_from('<Q', opcode_and_length, 1)
            if end + 9 + length > size:
                break
            end += 9 + length
            stream.seek(end)
    shutil.copyfile(source, target)
    with target.open('r+b') as out:
        out.truncate(end)
        out.seek(end)
        out.write(struct.pack('<BQI', _MCAP_DATA_END, 4, 0))
        out.write(struct.pack('<BQQQI', _MCAP_FOOTER, 20, 0, 0, 0))
        out.write(_MCAP_MAGIC)


def _sqlite_rolled_back(path, workdir):
    """A copy of a sqlite3 bag in which sqlite itself has rolled back any open transaction.

    rosbags opens databases read-only and immutable, which would read a
    half-written transaction as it lies on disk.
    """
    copy = workdir / path.name
    shutil.copy2(path, copy)
    journal = path.with_name(path.name + '-journal')
    if journal.exists():
        shutil.copy2(journal, workdir / journal.name)
    try:
        with sqlite3.connect(copy) as connection:
            connection.execute('SELECT count(*) FROM sqlite_master').fetchone()
    except sqlite3.DatabaseError as error:
        raise BagError(f'{path}: not a readable sqlite3 database ({error})') from error
    return copy
