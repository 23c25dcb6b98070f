"""The readiness contract: "the controller is in the loop", decided in one place.

Releasing the twin (or letting go of the robot) before the controller acts
on it drops it. Counting torque messages is not enough: lqr_node's
degraded mode sends torques of its own while no state arrives, and a twin
that hears those reports fresh commands. So the loop is ready only when all
of these hold:

1. **estimator**: kalman_node is past its gyro calibration (diagnostics
   ``calibrating`` false) and publishes ``state``;
2. **controller**: lqr_node is armed and has answered ``answers`` states
   with torques that carry those states' stamps (degraded-mode outputs carry
   the controller's own clock and never count). A caller that arms it last,
   as one arms the robot (``armed=False``), gets "ready" from a disarmed
   controller that reports and has not latched a fall: disarmed, it is
   silent, so its answers can only be proved once armed (set ``armed`` and
   wait again);
3. **wheels** (when the graph has a node that applies the torques and
   counts it): it reports ``answers`` applied commands that answer a sample of
   the loop (``commands_answering_samples``). sim_node counts the commands
   stamped with one of its own samples; on the robot's graph qik_node counts
   those stamped with one of the estimator's states that it sent to the Qik;
4. **one writer per loop topic**: no loop node reports a second writer of
   a loop topic (``writers<topic>`` in its diagnostics,
   :mod:`balbot_model.topic_writers`); a second sim_node once left "ready"
   standing while the loop it had joined fell;
5. **recorder** (when the graph records): the recorder's diagnostics list
   every topic in ``recorded`` (``messages<topic>``), so it joins none of
   them while the robot balances. A reader that joins a loop topic can stop
   the topic's writer, most likely while Fast DDS opens the new reader's
   shared-memory port. In 1 kHz starts of the main job, kalman_node's or
   lqr_node's writes stopped for 333-338 ms (once 672 ms) in 2 of 6, 3 of 6
   and 2 of 6 starts. Over UDP alone it happened in none of 12. Without the recorder, it happened once
   in 10, at the loop's very first write. The twin once fell that way right
   after its release (bench/README.md, "A reader joining the loop").
   Releasing only after the recorder has joined also puts the whole free
   run in the bag.

:class:`LoopReadiness` is the decision, on plain values; :class:`ReadinessMonitor`
feeds it from the graph. While not ready, :meth:`LoopReadiness.missing` names
the first missing link and the node responsible.
"""

import threading
import time
from collections import deque

from balbot_model import interface
from balbot_model.topic_writers import KEY_WRITERS, writers_fault, writers_from_text
from balbot_node.client import wait_until
from balbot_node.errors import NotReadyError

__all__ = ['LoopReadiness', 'ReadinessMonitor']

REMEMBERED_STATES = 2000  # state stamps kept to match torques against (10 s at 200 Hz)
WHEEL_NODES = {interface.HARDWARE_SIM: 'sim_node', interface.HARDWARE_DRIVE: 'qik_node'}  # default names


def _flag(values, key):
    return values.get(key) == 'True'


class LoopReadiness:
    """Counts what proves the loop closed.

    :param answers: how many answered states (and twin-applied commands) prove it [-].
    :param estimator: require kalman_node's calibration to be over (False when the controller is fed
        the ground truth ``sim/state`` directly).
    :param wheels: the hardware id of the node that must have applied the answers
        (``interface.HARDWARE_SIM`` for sim_node, ``HARDWARE_DRIVE`` for qik_node), None for no such link.
    :param recorded: fully qualified topics (``/state``, ...) the recorder must record first; () for none.
    :param armed: require the controller armed; False for a caller that arms it once the rest is ready.
    """

    def __init__(self, answers=50, estimator=True, wheels=interface.HARDWARE_SIM, recorded=(), armed=True):
        self.needed = answers
        self.estimator, self.wheels, self.armed = estimator, wheels, armed
        self.recorded = tuple(recorded)
        self.states = 0
        self.answered = 0
        self._stamps = deque()
        self._known = set()
        self._status = {}  # hardware id -> (node name, {key: value})
        self._lock = threading.Lock()

    def on_state(self, stamp_ns):
        with self._lock:
            self.states += 1
            self._stamps.append(stamp_ns)
            self._known.add(stamp_ns)
            if len(self._stamps) > REMEMBERED_STATES:
                self._known.discard(self._stamps.popleft())

    def on_torque(self, stamp_ns):
        """Count a torque that answers a state; returns whether it did."""
        with self._lock:
            if stamp_ns in self._known:
                self.answered += 1
                return True
            return False

    def on_status(self, hardware_id, name, values):
        """One DiagnosticStatus: its hardware id, name and {key: value}."""
        with self._lock:
            self._status[hardware_id] = (name.split(':')[0], dict(values))

    def _node(self, hardware_id, default):
        return self._status.get(hardware_id, (default, {}))

    def missing(self):
        """None when the controller is in the loop, else what is missing, naming the node."""
        with self._lock:
            estimator, estimator_values = self._node(interface.HARDWARE_ESTIMATOR, 'kalman_node')
            controller, controller_values = self._node(interface.HARDWARE_CONTROLLER, 'lqr_node')
            twin, _ = self._node(interface.HARDWARE_SIM, 'sim_node')
            if self.estimator:
                if interface.HARDWARE_ESTIMATOR not in self._status:
                    return f'no diagnostics from {estimator}: not running, or not discovered yet'
                if _flag(estimator_values, interface.KEY_CALIBRATING):
                    return f'{estimator} is calibrating the gyro (the robot must be held still)'
            if self.states == 0:
                return f'no state from {estimator if self.estimator else twin}'
            second_writer = self._second_writer()
            if second_writer is not None:
                return second_writer
            if (not self.armed and interface.HARDWARE_CONTROLLER in self._status
                    and not _flag(controller_values, interface.KEY_ARMED)
                    and not _flag(controller_values, interface.KEY_FALLEN)):
                return self._recorder_missing() if self.recorded else None  # silent until armed: module docstring
            if self.answered < self.needed:
                return (f'{controller} answered {self.answered} of {self.states} states (needs {self.needed}): '
                        'not running, or not matched to state/wheel_torque yet')
            if interface.HARDWARE_CONTROLLER not in self._status:
                return f'no diagnostics from {controller} yet'
            if _flag(controller_values, interface.KEY_FALLEN):
                return f'{controller} has latched a fall: call enable'
            if self.armed and not _flag(controller_values, interface.KEY_ARMED):
                return f'{controller} is disarmed: call enable'
            if self.wheels is not None:
                wheels, wheel_values = self._node(self.wheels, WHEEL_NODES.get(self.wheels, self.wheels))
                applied = int(wheel_values.get(interface.KEY_ANSWERED_COMMANDS, 0))
                if applied < self.needed:
                    return (f'{wheels} applied {applied} commands answering the loop\'s samples (needs '
                            f'{self.needed}): wheel_torque from {controller} is not reaching it')
            if self.recorded:
                return self._recorder_missing()
            return None

    def _second_writer(self):
        """The fault of the first loop topic a loop node reports two writers of, naming the node; else None."""
        for name, values in self._status.values():
            for key, value in values.items():
                if key.startswith(KEY_WRITERS):
                    fault = writers_fault(key[len(KEY_WRITERS):], writers_from_text(value))
                    if fault is not None:
                        return f'{fault} (reported by {name})'
        return None

    def _recorder_missing(self):
        recorder, values = self._node(interface.HARDWARE_RECORDER, 'recorder')
        if interface.HARDWARE_RECORDER not in self._status:
            return f'no diagnostics from the {recorder}: not running, or not discovered yet'
        absent = [topic for topic in self.recorded if f'{interface.KEY_RECORDED_MESSAGES}{topic}' not in values]
        if absent:
            return f'{recorder} does not record {", ".join(absent)} yet'
        return None


class ReadinessMonitor:
    """Feeds a :class:`LoopReadiness` from the graph through a :class:`~balbot_node.client.GraphClient`.

    :param client: the GraphClient whose node subscribes.
    :param state_topic: the controller's input (``state``, or ``sim/state`` when it is remapped).
    :param readiness: the contract to feed (default: every link, 50 answers).
    """

    def __init__(self, client, state_topic=interface.TOPIC_STATE, readiness=None):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.client = client
        self.readiness = readiness or LoopReadiness()
        self.last_answer = None  # time.monotonic() of the last torque that answered a state
        deep_best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        node = client.node
        self.subscriptions = [
            node.create_subscription(JointState, state_topic, self._on_state, deep_best_effort),
            node.create_subscription(JointState, interface.TOPIC_WHEEL_TORQUE, self._on_torque, deep_best_effort),
            node.create_subscription(DiagnosticArray, interface.TOPIC_DIAGNOSTICS, self._on_diagnostics, 50),
        ]

    def _on_state(self, message):
        self.readiness.on_state(_stamp_ns(message))

    def _on_torque(self, message):
        if self.readiness.on_torque(_stamp_ns(message)):
            self.last_answer = time.monotonic()

    def _on_diagnostics(self, message):
        for status in message.status:
            self.readiness.on_status(status.hardware_id, status.name, ((v.key, v.value) for v in status.values))

    def wait(self, timeout, processes=()):
        """Until the loop is ready; :class:`NotReadyError` naming the missing link otherwise.

        :param processes: objects with ``alive()`` and ``log_path`` (NodeProcess): one that dies ends
            the wait at once.
        """
        dead = []

        def ready_or_dead():
            dead[:] = [p for p in processes if not p.alive()]
            return bool(dead) or self.readiness.missing() is None

        try:
            wait_until(ready_or_dead, timeout, lambda: f'the loop is not closed: {self.readiness.missing()}')
        except TimeoutError as error:
            raise NotReadyError(f'{error}; node logs: ' + ', '.join(str(p.log_path) for p in processes)) from None
        if dead:
            raise NotReadyError('node exited before the loop closed: '
                                + ', '.join(f'{p.log_path} (exit {p.process.returncode})' for p in dead))

    def wait_live(self, max_age=0.05, timeout=10.0):
        """Until a torque answering a state came within the last ``max_age`` [s]: the loop is running now.

        The contract, once met, says the loop closed; letting go of the robot right then needs it to be
        running still. On a shared VM the host takes a vCPU away for 100 ms at times (docs/robot.md,
        "Real-time scheduling"): released inside such a stall, the robot starts without its controller.
        """
        def live():
            return self.last_answer is not None and time.monotonic() - self.last_answer <= max_age

        def last():
            return 'never' if self.last_answer is None else f'{time.monotonic() - self.last_answer:.3f} s ago'

        wait_until(live, timeout, lambda: f'an answered state within {max_age:g} s (last: {last()})')

    def close(self):
        """Stop listening: the subscriptions cost CPU once the loop is known to run."""
        for subscription in self.subscriptions:
            self.client.node.destroy_subscription(subscription)
        self.subscriptions = []


def _stamp_ns(message):
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
