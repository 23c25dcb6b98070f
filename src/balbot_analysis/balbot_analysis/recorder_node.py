"""recorder_node: record balbot topics to a rosbag2 bag without ros2cli.

For pip-only installs, where ``ros2 bag record`` does not exist. Raw CDR in,
raw CDR out: messages are never deserialized. Topic selection, QoS matching
and the bag live in :mod:`balbot_analysis.recording`; this node only talks
to the graph.

Parameters (all read-only after start):

- ``output`` (string): bag directory to create; empty gives
  ``balbot_YYYY_MM_DD-HH_MM_SS`` in the working directory. An existing path
  is an error; nothing is overwritten.
- ``storage`` (string): ``mcap`` (default) or ``sqlite3``.
- ``topics`` (string array): topics to record, relative to the node's
  namespace; default the balbot interface.
- ``all_topics`` (bool): record every topic instead.
- ``discovery_period`` [s]: how often to look for new topics (default 1.0).
- ``flush_period`` [s]: how often to push data to disk (default 1.0); a
  killed recorder loses at most this much.

SIGINT or SIGTERM closes the bag (summary and ``metadata.yaml``). A bad
``--params-file`` or parameter is one line on stderr and exit code 1.

A full disk, or any OSError while writing (ENOSPC, EDQUOT, EFBIG, EIO; for
sqlite3 also "database or disk is full"), ends the recording the same way:
the bag is closed at once with what its file held by then (summary and
``metadata.yaml`` counting exactly that, so rosbags reads back a clean
prefix; what was not yet flushed, at most ``flush_period`` or one 1 MiB
chunk, is lost), the node logs one ERROR line naming the bag, the error
("no space left on device (ENOSPC)") and the messages kept and lost, stops
as on SIGTERM, and exits with code 1, without a traceback. It does not try
to record on: a disk that is full stays full, and a recording with a gap
would pass for a whole one. If even the summary finds no room, the MCAP
file is closed without it (readers scan it), and if that fails too the bag
is left as a killed recorder leaves it, which ``recover`` completes; the
ERROR line says which (:mod:`balbot_analysis.bag_io`). Tested on a real
full tmpfs and under a file-size limit (``tests/integration/test_recorder.py``).

The node runs through :func:`balbot_node.runtime.run_node`, every balbot
node's ``main()``, on rclpy's EventsExecutor: rclpy's default executor
rebuilds its wait set in Python for every message and cost 240-290 µs of
CPU per recorded message at the twin's ~1200 messages/s, against 45-81 µs
now and 50-67 µs for a raw subscriber that does nothing
(``bench/bench_recorder.py``).

Log time is the receive time on the node's clock, read in the
subscription callback. With ``use_sim_time`` false (the default) that clock
is the system clock, and the callback reads it with :func:`time.time_ns`
(the same ``CLOCK_REALTIME``, ~3 µs cheaper per message than
``get_clock().now()``); with ``use_sim_time`` true (fixed at start-up, as on
every balbot node: :mod:`balbot_node.sim_time`) it reads the ROS clock
(``/clock``), as ``ros2 bag record --use-sim-time`` does.
"""

import importlib
import signal
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from balbot_analysis.bag_io import BagError, qos_profile
from balbot_analysis.recording import BALBOT_TOPICS, Recording, check_period, default_output_path, subscription_policy
from balbot_model import interface
from balbot_model.shutdown import stop_requested
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.parameters import declare_parameter
from balbot_node.runtime import run_node

#: Subscription history depth [messages]: one second of the fastest loop (1 kHz), so a recorder held up for
#: a few hundred ms (a busy or stalled host) loses nothing to its own keep-last history.
QUEUE_DEPTH = 1000


class RecorderNode(Node):
    def __init__(self):
        super().__init__('recorder')
        # All read at start-up. The periods' ranges (10 ms to a minute) are finite and physical; check_period
        # is the recorder core's own check of the same (> 0, finite).
        output = declare_parameter(self, 'output', '', "bag directory to create, which must not exist; '' is "
                                   'balbot_<date>-<time> in the working directory')
        storage = declare_parameter(self, 'storage', 'mcap', "bag storage: 'mcap' or 'sqlite3'")
        topics = declare_parameter(self, 'topics', list(BALBOT_TOPICS),
                                   "topics to record, relative to the node's namespace (unless all_topics)")
        all_topics = declare_parameter(self, 'all_topics', False, 'record every topic instead of topics')
        discovery_period = check_period('discovery_period', declare_parameter(
            self, 'discovery_period', 1.0, 'how often the graph is searched for new topics', 's', 0.01, 60.0))
        flush_period = check_period('flush_period', declare_parameter(
            self, 'flush_period', 1.0, 'how often the bag is flushed; a killed recorder loses at most this', 's',
            0.01, 60.0))
        output = output or default_output_path()
        self.recording = Recording(
            output,
            storage=storage,
            topics=topics,
            all_topics=all_topics,
            namespace=self.get_namespace(),
            on_failure=self._recording_failed,
        )
        self.now_ns = time.time_ns
        self._pick_log_clock()
        self.add_post_set_parameters_callback(lambda _: self._pick_log_clock())
        self.get_logger().info(f'recording to {output} ({self.recording.writer.storage})')
        self.diagnostics = DiagnosticsPublisher(self, self.recording.health, f'{self.get_name()}: recorder',
                                                interface.HARDWARE_RECORDER)
        self.create_timer(discovery_period, self.discover_topics)
        self.create_timer(flush_period, self.recording.flush)
        self.discover_topics()

    def discover_topics(self):
        for topic, types in self.get_topic_names_and_types():
            if not self.recording.consider(topic, types):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: wait for a publisher to match its QoS
            message_class = self.message_class(types[0])
            if message_class is None:
                continue
            offered = [p.qos_profile for p in publishers]
            if not self.recording.start(topic, types[0], [_as_bag_qos(q) for q in offered]):
                return  # the bag could not take it: the recording is over
            self.create_subscription(
                message_class, topic, self.writer_for(topic), self.subscription_qos(offered), raw=True
            )
            self.get_logger().info(f'recording {topic} ({types[0]})')

    def message_class(self, msgtype):
        package, kind, name = msgtype.split('/')
        try:
            return getattr(importlib.import_module(f'{package}.{kind}'), name)
        except (ImportError, AttributeError):
            self.recording.health.reject('type_not_importable')
            return None

    @staticmethod
    def subscription_qos(offered):
        reliability, durability = subscription_policy(
            [(_policy_name(q.reliability), _policy_name(q.durability)) for q in offered]
        )
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=QUEUE_DEPTH,
            reliability=ReliabilityPolicy[reliability.upper()],
            durability=DurabilityPolicy[durability.upper()],
        )

    def _pick_log_clock(self):
        """Log times from the system clock, or the ROS clock while ``use_sim_time`` is true."""
        if self.get_parameter('use_sim_time').value:
            self.now_ns = lambda: self.get_clock().now().nanoseconds
        else:
            self.now_ns = time.time_ns  # what the ROS clock reads without sim time, without its overhead

    def writer_for(self, topic):
        write_topic = self.recording.writer_for(topic)

        def write(raw):
            write_topic(self.now_ns(), raw)

        return write

    def _recording_failed(self, message):
        """A write failed and the bag is closed: one ERROR line, then stop as SIGTERM does (exit code 1: main)."""
        if self.context.ok():
            self.get_logger().error(message)
            self.diagnostics.publish()
        else:
            _plain_logger().error(message)
        if stop_requested() is None:  # not already stopping (a failure in close)
            signal.raise_signal(signal.SIGTERM)

    def close(self):
        self.recording.close()
        if self.recording.failure is None:
            # The context may be shut down already (SIGINT/SIGTERM): log without rosout.
            _plain_logger().info(f'closed bag {self.recording.writer.path}')


def _plain_logger():
    return rclpy.logging.get_logger('balbot_analysis.recorder')


def _policy_name(policy):
    return policy.name.lower()


def _as_bag_qos(profile):
    """The publisher's offered QoS, as ``ros2 bag record`` stores it."""
    return qos_profile(
        reliability=_policy_name(ReliabilityPolicy(profile.reliability)),
        durability=_policy_name(DurabilityPolicy(profile.durability)),
        history=_policy_name(HistoryPolicy(profile.history)),
        depth=profile.depth,
        deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds,
        liveliness=_policy_name(LivelinessPolicy(profile.liveliness)),
        lease_ns=profile.liveliness_lease_duration.nanoseconds,
    )


def main(args=None):
    started = []

    def start():
        started.append(RecorderNode())
        return started[-1]

    try:
        run_node('recorder_node', start, args, RecorderNode.close, start_errors=(BagError,))
    except SystemExit as end:
        # run_node ends a stopped node with 0; a recording that a write ended (its ERROR line logged) is a failure.
        if end.code in (0, None) and started and started[-1].recording.failure is not None:
            sys.exit(1)
        raise


if __name__ == '__main__':
    main()
