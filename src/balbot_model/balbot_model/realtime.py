"""Real-time scheduling for the loop's processes (drivers or twin, estimator, controller).

On a loaded machine the scheduler shares the cores fairly, so a CPU-bound
neighbour delays the sensor → estimator → controller chain by whole
milliseconds; the balancing loop then loses samples in bursts. The ROS 2
real-time guidance ("Understanding real-time programming", ros2_control's
``lock_memory``/``thread_priority``) is to run the control path under
``SCHED_FIFO`` and to lock its memory so that no page fault stalls it:

- :func:`request_realtime` puts **every thread** of the calling process
  under ``SCHED_FIFO`` at ``priority`` (threads started later inherit it; the
  DDS threads that deliver samples exist already when a node can read its
  parameters, so they are switched too), and with ``lock_memory``
  ``mlockall(MCL_CURRENT | MCL_FUTURE)``;
- with ``max_wakeup_latency`` ≥ 0 it also asks the kernel to keep every
  CPU in idle states it can leave within that time (PM QoS, the
  ``/dev/cpu_dma_latency`` request that cyclictest makes), for as long as
  the process lives. A sample that arrives while a core sleeps waits for it
  to wake: here, on a virtual machine whose idle cores halt, each hop
  (write → the reader's callback) took 260-360 µs at 200 Hz, and 210 µs with
  the limit at 0 (sensor-to-torque p50 0.97 → 0.75 ms, p99 2.05 → 1.14 ms,
  bench/README.md, "The CPU wake-up limit"). The price is power: at 0 an x86 core polls
  instead of halting while the loop runs; on an arm64 board the shallowest
  state (WFI) stays allowed;
- BLAS runs single-threaded in such a process (threadpoolctl): OpenBLAS
  worker threads spin while they wait for work, and at FIFO priority two
  spinning workers on two cores starve the node's own thread for good (a
  run-time LQR redesign hung lqr_node that way). The loop's matrices are
  2×2 to 4×4: threads buy nothing there;
- :func:`freeze_start_up_objects` takes what a node built at start-up out
  of Python's cyclic garbage collector (``gc.freeze``). A node imports
  rclpy, numpy, scipy, filterpy or python-control: 30 000-125 000 objects
  that every full collection walks, and a full collection comes within
  the first minute whatever the node does. Measured in a 1 kHz run of the
  main job on the project's two-core machine, it took 14-17 ms in
  sim_node, 39-49 ms in kalman_node and 61-67 ms in lqr_node: that long
  the node heard nothing, so lqr_node dropped the states beyond its
  50-deep queue, and on the robot its watchdog could not have bridged the
  gap either (it runs in the same thread). Every balbot node calls it
  (:func:`balbot_node.runtime.run_node`), FIFO or not;
- it never raises: without the privilege (an ordinary user with no
  ``rtprio`` limit) the node runs on as before and reports why.

Granting it on the robot: either run the nodes as a user with
``@realtime - rtprio 98`` and ``@realtime - memlock unlimited`` in
``/etc/security/limits.d/`` (and that user in group ``realtime``), or start
them from a systemd unit with ``LimitRTPRIO=98`` and ``LimitMEMLOCK=infinity``
(docs/robot.md, "Real-time scheduling"). No rclpy here.
"""

import ctypes
import ctypes.util
import gc
import os
import struct
from dataclasses import dataclass

import threadpoolctl

__all__ = ['RealtimeResult', 'freeze_start_up_objects', 'hold_wakeup_latency', 'request_realtime']

MCL_CURRENT, MCL_FUTURE = 1, 2
CPU_LATENCY_DEVICE = '/dev/cpu_dma_latency'
_held_latency_requests = []  # open PM QoS files: the kernel keeps a request while its file is open


@dataclass(frozen=True)
class RealtimeResult:
    """What the process got. :param scheduling: e.g. ``'SCHED_FIFO 50'`` or ``'SCHED_OTHER'``.
    :param memory_locked: mlockall succeeded. :param detail: why something was refused, else ''.
    :param wakeup_latency: the CPU wake-up limit the kernel holds for the process [s], None for none."""

    scheduling: str
    memory_locked: bool
    detail: str
    wakeup_latency: float | None = None

    @property
    def granted(self):
        return self.scheduling.startswith('SCHED_FIFO')

    def describe(self):
        """One line for diagnostics: ``'SCHED_FIFO 50, memory locked, CPU wake-up ≤ 0 µs'``."""
        parts = [self.scheduling]
        if self.memory_locked:
            parts.append('memory locked')
        if self.wakeup_latency is not None:
            parts.append(f'CPU wake-up ≤ {round(self.wakeup_latency * 1e6)} µs')
        return ', '.join(parts)


def request_realtime(priority, lock_memory=True, max_wakeup_latency=None):
    """Ask for ``SCHED_FIFO`` at ``priority`` (1-99; 0 asks for nothing) for all threads.

    :param lock_memory: also ``mlockall``.
    :param max_wakeup_latency: also limit how long an idle CPU may take to wake [s], for the life
        of the process (module docstring); None or < 0 asks for no limit.
    :returns: :class:`RealtimeResult`; nothing is raised when the OS refuses.
    """
    if priority <= 0:
        return RealtimeResult('SCHED_OTHER', False, 'not requested (realtime_priority 0)')
    threadpoolctl.threadpool_limits(limits=1)  # before any thread turns FIFO: see the module docstring
    problems = []
    scheduling = 'SCHED_OTHER'
    try:
        param = os.sched_param(priority)
        for thread in _threads():
            try:
                os.sched_setscheduler(thread, os.SCHED_FIFO, param)
            except ProcessLookupError:
                continue  # the thread ended meanwhile
        scheduling = f'SCHED_FIFO {priority}'
    except (OSError, AttributeError) as error:
        problems.append(f'SCHED_FIFO {priority} refused ({_reason(error)})')
    locked = False
    if lock_memory:
        locked, why = _lock_memory()
        if not locked:
            problems.append(f'mlockall refused ({why})')
    held = None
    if max_wakeup_latency is not None and max_wakeup_latency >= 0.0:
        why = _limit_wakeup_latency(max_wakeup_latency)
        if why:
            problems.append(f'CPU wake-up limit refused ({why})')
        else:
            held = max_wakeup_latency
    return RealtimeResult(scheduling, locked, '; '.join(problems), held)


def freeze_start_up_objects():
    """Move every object alive now into the collector's permanent generation; returns how many.

    A full collection first, so that start-up garbage is freed, not kept for good. Objects made
    later are collected as before; the frozen ones are never walked again (Python's ``gc.freeze``,
    meant for this: long-lived start-up state).
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def _threads():
    try:
        return [int(name) for name in os.listdir('/proc/self/task')]
    except OSError:
        return [0]


def _lock_memory():
    name = ctypes.util.find_library('c')
    if name is None:
        return False, 'no C library'
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
        return True, ''
    return False, os.strerror(ctypes.get_errno())


def hold_wakeup_latency(seconds):
    """Ask the kernel to wake idle CPUs within ``seconds`` until the returned file descriptor is closed.

    The PM QoS CPU latency request: the kernel takes the smallest request any process holds.

    :raises OSError: no permission for :data:`CPU_LATENCY_DEVICE`, or no such device.
    """
    descriptor = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY | os.O_CLOEXEC)
    try:
        os.write(descriptor, struct.pack('=i', round(seconds * 1e6)))  # the kernel reads a native s32 [µs]
    except OSError:
        os.close(descriptor)
        raise
    return descriptor


def _limit_wakeup_latency(seconds):
    """Hold the request for the life of the process; '' on success, else why not."""
    try:
        descriptor = hold_wakeup_latency(seconds)
    except OSError as error:
        return f'{CPU_LATENCY_DEVICE}: {_reason(error)}'
    _held_latency_requests.append(descriptor)  # never closed: closing it would end the request
    return ''


def _reason(error):
    return getattr(error, 'strerror', None) or str(error)
