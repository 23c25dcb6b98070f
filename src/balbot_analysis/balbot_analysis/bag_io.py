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

A write can fail: a full disk (ENOSPC), a quota (EDQUOT), a file-size
limit (EFBIG), an I/O error (EIO), or sqlite3's "database or disk is full";
every such error is treated alike. The writer then closes the bag as it was
the last time it was whole in the file (its last :meth:`BagWriter.flush` or,
for MCAP, its last complete 1 MiB chunk), with summary and
``metadata.yaml`` counting exactly what the file holds, and raises
:class:`BagWriteError`. What was not yet in the file (the pending chunk or
transaction) is lost. Closing needs a little room: the failed write's
partial tail is cut off first, which frees some. If the summary still does
not fit, an MCAP file is closed with an empty footer, which readers scan
(``metadata.yaml`` is still written); if even that fails, the bag is left
as a killed recorder leaves it, which :func:`read_bag` reads and
:func:`recover` completes.
"""

import errno
import os
import shutil
import sqlite3
import struct
import tempfile
from collections import defaultdict
from contextlib import ExitStack, suppress
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk
from rosbags.typesys import Stores, get_typestore

#: The message definitions bags are written with: ROS 2 Jazzy's.
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
STORAGE_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_MCAP_DATA_END, _MCAP_FOOTER = 0x0F, 0x02
_INFINITE_NS = 2**63 - 1
#: DataEnd (no CRC), a footer without summary, the closing magic.
_MCAP_END_WITHOUT_SUMMARY = (
    struct.pack('<BQI', _MCAP_DATA_END, 4, 0) + struct.pack('<BQQQI', _MCAP_FOOTER, 20, 0, 0, 0) + _MCAP_MAGIC
)
#: What a storage raises when the disk does not take a write: OSError (ENOSPC, EDQUOT, EFBIG, EIO, ...) from
#: MCAP's file, sqlite3.Error (SQLITE_FULL, SQLITE_IOERR) from sqlite3's.
_WRITE_ERRORS = (OSError, sqlite3.Error)


class BagError(Exception):
    """A bag cannot be written or read; the message names the bag and the reason."""


class BagWriteError(BagError):
    """Writing failed (full disk, quota, I/O error); the bag is closed with what its file held by then.

    The message names the bag, the error and what was kept. :attr:`kept`: the messages the closed bag holds.
    """

    def __init__(self, message, kept):
        super().__init__(message)
        self.kept = kept


class _McapStorage(McapWriter):
    """rosbags' MCAP writer, which tells :attr:`chunk_closed` when a chunk is in the file (handed to the kernel)."""

    chunk_closed = None

    def close_chunk(self):
        super().close_chunk()
        self.bio.flush()
        if self.chunk_closed is not None:
            self.chunk_closed()


class _Writer(Writer):
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapStorage}


@dataclass(frozen=True)
class _Whole:
    """A bag's state when its file was last whole: what a failed write falls back to.

    :param connections: how many of the writer's connections (topics) the file has.
    :param counts: messages in the file per connection id.
    :param start_ns, end_ns: first and last log time in the file.
    :param offset: MCAP: where the file's last complete record ends [bytes].
    :param chunks, schemas: MCAP: how many chunks and schemas the file has.
    """

    connections: int
    counts: dict
    start_ns: int
    end_ns: int
    offset: int = 0
    chunks: int = 0
    schemas: int = 0


class _Ending:
    """The storage rosbags' Writer.close ends when the real one could not take its summary."""

    def __init__(self, path, finish):
        self.path = path
        self.close = lambda version, metadata: finish()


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
        self._writer = _Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        try:
            self._writer.open()
            if storage == 'mcap':
                self._writer.storage.bio.flush()
        except Exception as error:
            raise BagError(f'{self.path}: cannot create bag: {error}') from error
        # rosbags writes an empty custom_data as null; rosbag2 decodes it as a map.
        self._writer.set_custom_data('writer', 'balbot_analysis')
        self._connections = {}
        self.counts = {}
        #: The BagWriteError of a failed write, once one failed; the bag is closed then.
        self.failure = None
        self._whole = None
        self._note_whole()
        if storage == 'mcap':
            self._writer.storage.chunk_closed = self._note_whole

    def add_topic(self, topic, msgtype, offered_qos_profiles=()):
        """Register ``topic`` with its type (e.g. ``'sensor_msgs/msg/Imu'``)."""
        if msgtype not in TYPESTORE.types:
            raise BagError(f"{topic}: message type '{msgtype}' is not in the ROS 2 Jazzy typestore")
        if topic in self._connections:
            raise BagError(f'{topic}: added twice')
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=list(offered_qos_profiles)
            )
        except _WRITE_ERRORS as error:  # sqlite3 writes the topic into its database
            raise self._failed(error) from error
        self.counts[topic] = 0

    def has_topic(self, topic):
        return topic in self._connections

    def write(self, topic, log_time_ns, raw):
        """Write one CDR-serialized message with its log time [ns since epoch].

        :raises BagWriteError: the disk did not take it (the bag is closed then).
        """
        try:
            self._writer.write(self._connections[topic], int(log_time_ns), raw)
        except _WRITE_ERRORS as error:
            raise self._failed(error, unwritten=1) from error
        self.counts[topic] += 1

    def writer_for(self, topic):
        """``write(log_time_ns, raw)`` for one topic: :meth:`write` with its lookups done once.

        The recorder's per-message path (one dictionary look-up less than :meth:`write`);
        ``log_time_ns`` must be an int [ns since epoch]. The record itself is rosbags' to write.
        Raises :class:`BagWriteError` as :meth:`write` does.
        """
        connection = self._connections[topic]
        write = self._writer.write
        counts = self.counts

        def write_topic(log_time_ns, raw):
            try:
                write(connection, log_time_ns, raw)
            except _WRITE_ERRORS as error:
                raise self._failed(error, unwritten=1) from error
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

        :raises BagWriteError: the disk did not take it (the bag is closed then).
        """
        storage = self._writer.storage
        if storage is None:
            return
        try:
            if self.storage == 'mcap':
                if storage.chunk.bio.tell():
                    storage.close_chunk()
                storage.bio.flush()
                os.fsync(storage.bio.fileno())
            else:
                storage.conn.commit()
                self._note_whole()
        except _WRITE_ERRORS as error:
            raise self._failed(error) from error

    def close(self):
        """Write the summary and ``metadata.yaml``; the bag is complete.

        :raises BagWriteError: the disk did not take them (the bag is closed as it was at its last flush then).
        """
        if self._writer.storage is not None:
            try:
                self._writer.close()
            except _WRITE_ERRORS as error:
                raise self._failed(error) from error

    def _note_whole(self):
        """The file is whole now (just opened, flushed or, MCAP, a chunk written): what a failure falls back to."""
        writer, storage = self._writer, self._writer.storage
        if self.storage == 'mcap':  # at a chunk written by rosbags' write, Writer.counts lacks the last message
            self._whole = _Whole(len(writer.connections), dict(storage.channel_stats), storage.message_start_time,
                                 storage.message_end_time, storage.bio.tell(), len(storage.chunks),
                                 len(storage.schemas))
        else:
            self._whole = _Whole(len(writer.connections), dict(writer.counts), writer.min_timestamp,
                                 writer.max_timestamp)

    def _failed(self, error, unwritten=0):
        """Close the bag as it was when last whole, after ``error``; the BagWriteError to raise.

        :param unwritten: messages handed over in the failed call (not in :attr:`counts`).
        """
        if self.failure is not None:
            return self.failure
        accepted = sum(self.counts.values()) + unwritten
        outcome = self._close_whole()
        kept = sum(self.counts.values())
        held = f'the {kept} messages it held by then ({accepted - kept} of {accepted} lost)'
        if outcome == 'closed':
            result = f'closed it with {held}'
        elif outcome == 'no summary':
            result = f'closed it with {held}, without the index it had no room for'
        elif outcome == 'no metadata':
            result = f'closed its file with {held}, but metadata.yaml did not fit: read_bag reads the file'
        else:
            result = (f'it keeps {held} but could not be closed ({outcome}): read_bag reads it, recover copies it '
                      'into a complete bag')
        self.failure = BagWriteError(f'{self.path}: cannot write the bag: {_reason(error)}; {result}', kept)
        return self.failure

    def _close_whole(self):
        """Roll the bag back to :attr:`_whole` and close it; 'closed', 'no summary' or why it stayed open."""
        writer, whole = self._writer, self._whole
        storage = writer.storage
        metadata_tmp = writer.metapath.with_suffix('.yaml.tmp')
        try:
            if storage is None:  # rosbags closed the storage file, then metadata.yaml failed
                return 'no metadata'
            _drop_unwritten(storage)
            del writer.connections[whole.connections:]
            writer.counts = {c.id: whole.counts.get(c.id, 0) for c in writer.connections}
            writer.added_types = {c.msgtype for c in writer.connections}
            writer.min_timestamp, writer.max_timestamp = whole.start_ns, whole.end_ns
            self.counts = {c.topic: writer.counts[c.id] for c in writer.connections}
            if self.storage == 'mcap':
                storage.chunk_closed = None
                del storage.chunks[whole.chunks:], storage.schemas[whole.schemas:]
                del storage.channels[whole.connections:]
                storage.channel_stats = dict(writer.counts)
                storage.message_start_time, storage.message_end_time = whole.start_ns, whole.end_ns
                storage.chunk = PendingChunk(_INFINITE_NS, 0, BytesIO(), defaultdict(list))
                endings = (('closed', lambda: _reopened(storage, whole.offset)),
                           ('no summary', lambda: _Ending(storage.path, lambda: _end_mcap(storage.path, whole.offset))))
            else:
                endings = (('closed', lambda: storage), ('closed', lambda: _Ending(storage.path, lambda: None)))
            reason = None
            for outcome, ending in endings:
                try:
                    writer.storage = ending()
                    writer.close()
                    return outcome
                except _WRITE_ERRORS as error:
                    reason = _reason(error)
                    if writer.storage is None:  # the file closed, then metadata.yaml did not fit
                        return 'no metadata'
                    _abandon(storage, whole.offset)
            return reason
        finally:
            writer.storage = None
            with suppress(OSError):
                metadata_tmp.unlink(missing_ok=True)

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


def _reason(error):
    """A write error on one line: 'no space left on device (ENOSPC)', 'database or disk is full (SQLITE_FULL)'."""
    if isinstance(error, OSError) and error.errno is not None:
        return f'{os.strerror(error.errno).lower()} ({errno.errorcode.get(error.errno, error.errno)})'
    text = ' '.join(str(error).split()) or type(error).__name__
    name = getattr(error, 'sqlite_errorname', None)
    return f'{text} ({name})' if name else text


def _drop_unwritten(storage):
    """Let go of what rosbags holds for the file and did not get into it (after a failed write)."""
    if isinstance(storage, McapWriter):
        with suppress(OSError):
            storage.bio.close()  # its buffer may hold the failed write's tail; the descriptor closes anyway
    else:
        with suppress(sqlite3.Error):
            storage.conn.rollback()  # back to the last commit (sqlite may have rolled back already)


def _abandon(storage, offset):
    """After a failed close: the file as it was when last whole, its handle closed."""
    if isinstance(storage, McapWriter):
        with suppress(OSError):
            storage.bio.close()
        with suppress(OSError):
            os.truncate(storage.path, offset)
    else:
        with suppress(sqlite3.Error):
            storage.conn.rollback()
        with suppress(sqlite3.Error):
            storage.conn.close()


def _reopened(storage, offset):
    """The MCAP storage, writing on at ``offset`` (the failed write's tail cut off, which frees its room)."""
    bio = storage.path.open('r+b')
    storage.bio = bio
    bio.truncate(offset)
    bio.seek(offset)
    return storage


def _end_mcap(path, offset):
    """End an MCAP file at ``offset`` with a DataEnd record and a footer without summary: readers scan it."""
    try:
        with path.open('r+b') as out:
            out.truncate(offset)
            out.seek(offset)
            out.write(_MCAP_END_WITHOUT_SUMMARY)
    except OSError:
        with suppress(OSError):
            os.truncate(path, offset)
        raise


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
        out.write(_MCAP_END_WITHOUT_SUMMARY)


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
