"""balbot_model.shutdown: a signal ends the spin between callbacks, never inside one."""

import os
import signal

import pytest

from balbot_model import shutdown


class ScriptedExecutor:
    """Stands in for an rclpy executor: each spin_once runs the next scripted 'callback'."""

    def __init__(self, callbacks):
        self.callbacks = list(callbacks)
        self.nodes = []
        self.timeouts = []
        self.finished = []

    def add_node(self, node):
        self.nodes.append(node)

    def spin_once(self, timeout_sec=None):
        self.timeouts.append(timeout_sec)
        index = len(self.timeouts) - 1
        if index < len(self.callbacks):
            self.callbacks[index]()
            self.finished.append(index)


@pytest.fixture
def restore_handlers():
    saved = {signum: signal.getsignal(signum) for signum in shutdown.STOP_SIGNALS}
    yield
    for signum, handler in saved.items():
        signal.signal(signum, handler)


def signal_self(signum):
    def callback():
        os.kill(os.getpid(), signum)
        # Python runs the handler right here, mid-callback; it must not raise.
        callback.survived = True

    return callback


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_in_a_callback_lets_it_finish_and_ends_the_spin(restore_handlers, signum):
    shutdown.stop_on_signals()
    raiser = signal_self(signum)
    executor = ScriptedExecutor([lambda: None, raiser, lambda: None])
    shutdown.spin_until_stopped(executor, 'node', lambda: True)
    assert raiser.survived
    assert executor.finished == [0, 1]  # the third callback never ran
    assert executor.nodes == ['node']
    assert shutdown.stop_requested() == signal.Signals(signum).name


def test_every_wait_has_a_timeout(restore_handlers):
    # EventsExecutor.spin_once() without one busy-loops and runs nothing (rclpy 7.1.6 wheels).
    shutdown.stop_on_signals()
    executor = ScriptedExecutor([lambda: None] * 3 + [signal_self(signal.SIGINT)])
    shutdown.spin_until_stopped(executor, 'node', lambda: True)
    assert executor.timeouts == [shutdown.SPIN_TIMEOUT] * 4 and 0.0 < shutdown.SPIN_TIMEOUT <= 0.5


def test_a_shut_down_context_ends_the_spin_without_a_signal(restore_handlers):
    shutdown.stop_on_signals()
    calls = iter([True, True, False])
    executor = ScriptedExecutor([lambda: None] * 5)
    shutdown.spin_until_stopped(executor, 'node', lambda: next(calls))
    assert executor.finished == [0, 1] and shutdown.stop_requested() is None


def test_a_signal_before_spinning_is_not_forgotten(restore_handlers):
    shutdown.stop_on_signals()
    os.kill(os.getpid(), signal.SIGTERM)  # e.g. while the node was still being constructed
    executor = ScriptedExecutor([lambda: None])
    shutdown.spin_until_stopped(executor, 'node', lambda: True)
    assert executor.finished == [] and shutdown.stop_requested() == 'SIGTERM'


STOPPABLE = '''
import sys, threading
from balbot_model import shutdown
shutdown.stop_on_signals()
answers = iter({answers})
shutdown.exit_when_stop_stalls(lambda: next(answers), deadline={deadline})
print('ready', flush=True)
{then}
'''
STUCK = '''
def stuck_in_teardown():
    threading.Event().wait()  # blocks in C, as a hung DDS destructor does
stuck_in_teardown()
'''
STOPS_ITSELF = '''
while shutdown.stop_requested() is None:
    threading.Event().wait(0.01)
sys.exit(0)
'''


def stop_after_ready(then, deadline, answers=(7,)):
    """Start a process running ``then`` under a stop deadline, SIGTERM it once ready: (status, stderr).

    :param answers: what the status callback returns at each deadline.
    """
    import subprocess
    import sys

    script = STOPPABLE.format(deadline=deadline, then=then, answers=list(answers))
    process = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    try:
        assert process.stdout.readline() == 'ready\n', process.stderr.read()
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=30)
    finally:
        process.kill()
    return process.returncode, stderr


def test_a_stop_stuck_past_the_deadline_ends_the_process_and_says_where_it_was():
    status, stderr = stop_after_ready(STUCK, deadline=0.3)
    assert status == 7, stderr  # what the status callback returned
    assert 'still running 0.3 s after the stop signal' in stderr
    assert 'stuck_in_teardown' in stderr  # the main thread's frame, from the traceback dump


def test_a_release_in_progress_gets_another_deadline():
    status, stderr = stop_after_ready(STUCK, deadline=0.2, answers=(None, None, 3))
    assert status == 3, stderr
    assert stderr.count('still running') == 1 and 'still running 0.6 s' in stderr  # once, when it exits


def test_a_stop_within_the_deadline_ends_as_the_process_decides():
    status, stderr = stop_after_ready(STOPS_ITSELF, deadline=5.0)
    assert status == 0 and 'still running' not in stderr, stderr
