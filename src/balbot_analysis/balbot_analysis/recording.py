"""What the recorder records, and how it subscribes (no rclpy).

The recorder node asks the graph for topics every ``discovery_period`` and
hands what it finds to a :class:`Recording`, which decides, once per topic,
whether to record it and with which subscription QoS, and writes the raw
messages to a :class:`~balbot_analysis.bag_io.BagWriter`.

Log time is the receive time on the recorder's clock, as ``ros2 bag record``
does; the header stamps stay inside the messages, so an analysis can use
either (sensor-to-torque latency is the log time of ``wheel_torque`` minus
its header stamp).

A write the disk does not take (ENOSPC, EDQUOT, EFBIG, EIO or any other
OSError; sqlite3's "database or disk is full") ends the recording: the
:class:`~balbot_analysis.bag_io.BagWriter` closes the bag with what its
file held by then, :attr:`Recording.failure` says so in one line (the bag,
the error, how many messages were kept and lost), ``on_failure`` is called
once with that line, and from then on nothing is written or started: the
recorder's job is over.
"""

import math
from datetime import datetime

from balbot_analysis.bag_io import TYPESTORE, BagWriteError, BagWriter, resolve
from balbot_model import interface
from balbot_model.health import Health

#: The balbot interface (docs/interfaces.md): recorded by default.
BALBOT_TOPICS = (
    interface.TOPIC_IMU_RAW, interface.TOPIC_JOINT_STATES, interface.TOPIC_STATE, interface.TOPIC_IMU_FILTERED,
    interface.TOPIC_WHEEL_TORQUE, interface.TOPIC_SIM_STATE, interface.TOPIC_DIAGNOSTICS,
    interface.TOPIC_EXCITATION, interface.TOPIC_MOTOR_VOLTAGE,
)
#: Of those, the ones only the robot's graph has (qik_node writes the motors' voltages; the twin has no motors
#: to write to): a twin's recording is complete without them.
ROBOT_ONLY_TOPICS = (interface.TOPIC_MOTOR_VOLTAGE,)


def twin_topics():
    """The topics a recording of the twin's graph holds: :data:`BALBOT_TOPICS` less :data:`ROBOT_ONLY_TOPICS`."""
    return tuple(topic for topic in BALBOT_TOPICS if topic not in ROBOT_ONLY_TOPICS)


def default_output_path(now=None):
    """``balbot_YYYY_MM_DD-HH_MM_SS``, in the style of ``ros2 bag record``."""
    return (now or datetime.now()).strftime('balbot_%Y_%m_%d-%H_%M_%S')


def subscription_policy(offered):
    """(reliability, durability) to subscribe with, given the publishers' offers.

    As ``ros2 bag record`` does: reliable only when every publisher is
    reliable (a reliable subscriber gets nothing from a best-effort
    publisher), transient-local only when every publisher is; otherwise best
    effort and volatile, which match any publisher.

    :param offered: ``[(reliability, durability), ...]`` per publisher, rclpy
        policy names in lower case.
    """
    if not offered:
        raise ValueError('no publishers to match')
    reliability = 'reliable' if all(r == 'reliable' for r, _ in offered) else 'best_effort'
    durability = 'transient_local' if all(d == 'transient_local' for _, d in offered) else 'volatile'
    return reliability, durability


def check_period(name, value):
    """A timer period [s] must be finite and positive."""
    if not (isinstance(value, float | int) and math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be a finite number of seconds > 0, got {value!r}')
    return float(value)


class Recording:
    """Topic bookkeeping of one recording into one bag.

    :param path: bag directory to create (must not exist).
    :param storage: ``'mcap'`` or ``'sqlite3'``.
    :param topics: names to record, relative to ``namespace``; ignored when
        ``all_topics``.
    :param all_topics: record every topic with a known type.
    :param namespace: the recorder's namespace, to resolve ``topics``.
    :param on_failure: called once with :attr:`failure` when a write fails.
    """

    def __init__(self, path, storage='mcap', topics=BALBOT_TOPICS, all_topics=False, namespace='/',
                 on_failure=None):
        self.writer = BagWriter(path, storage)
        self.wanted = {resolve(t, namespace) for t in topics}
        self.all_topics = all_topics
        self.health = Health()
        self.skipped = {}
        #: Once a write failed: the one line saying so (the bag is closed, nothing more is written).
        self.failure = None
        self.on_failure = on_failure

    def wants(self, topic):
        return self.all_topics or topic in self.wanted

    def consider(self, topic, types):
        """Whether to start recording ``topic`` (types as the graph reports them).

        A topic is judged once: one with several types, or a type outside
        the Jazzy typestore, is skipped and counted in :attr:`health`.
        """
        if self.failure is not None or self.writer.has_topic(topic) or topic in self.skipped or not self.wants(topic):
            return False
        if len(types) != 1:
            return self._skip(topic, 'several_types', f'{len(types)} types: {", ".join(types)}')
        if types[0] not in TYPESTORE.types:
            return self._skip(topic, 'unknown_type', f'type {types[0]} not in the Jazzy typestore')
        return True

    def start(self, topic, msgtype, offered_qos_profiles):
        """Start recording ``topic``; False if that failed (a write failure: see :attr:`failure`)."""
        try:
            self.writer.add_topic(topic, msgtype, offered_qos_profiles)
        except BagWriteError as error:
            self._fail(error)
            return False
        self.health.record(f'{interface.KEY_RECORDED_MESSAGES}{topic}', 0)
        return True

    def write(self, topic, log_time_ns, raw):
        if self.failure is None:
            try:
                self.writer.write(topic, log_time_ns, raw)
            except BagWriteError as error:
                self._fail(error)

    def writer_for(self, topic):
        """``write(log_time_ns, raw)`` for a started topic, for its subscription callback; never raises."""
        write_topic = self.writer.writer_for(topic)

        def write(log_time_ns, raw):
            if self.failure is None:
                try:
                    write_topic(log_time_ns, raw)
                except BagWriteError as error:
                    self._fail(error)

        return write

    def flush(self):
        if self.failure is not None:
            return
        try:
            self.writer.flush()
        except BagWriteError as error:
            self._fail(error)
            return
        self._record_counts()

    def close(self):
        """Close the bag (if a write has not closed it already); never raises."""
        if self.failure is None:
            try:
                self.writer.close()
            except BagWriteError as error:
                self._fail(error)

    def _record_counts(self):
        for topic, count in self.writer.counts.items():
            self.health.record(f'{interface.KEY_RECORDED_MESSAGES}{topic}', count)

    def _fail(self, error):
        self.failure = str(error)
        self.health.set_fault(self.failure)
        self._record_counts()  # what the closed bag holds
        if self.on_failure is not None:
            self.on_failure(self.failure)

    def _skip(self, topic, reason, detail):
        self.skipped[topic] = detail
        self.health.reject(reason)
        return False
