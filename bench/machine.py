"""The machine a benchmark ran on, for its JSON and the README tables."""

import os
import platform
import time
from pathlib import Path


def cpu_model():
    for line in Path('/proc/cpuinfo').read_text().splitlines():
        if line.startswith('model name'):
            return line.split(':', 1)[1].strip()
    return platform.processor() or 'unknown'


def machine_description():
    """CPU model, core count (``nproc``), Python version, platform, and the load when asked."""
    return {'cpu': cpu_model(), 'nproc': len(os.sched_getaffinity(0)), 'python': platform.python_version(),
            'platform': platform.platform(), 'load_average': [round(v, 2) for v in os.getloadavg()]}


def sleep_overshoot(duration=30.0, period=0.001):
    """How late a bare ``time.sleep(period)`` wakes, over ``duration`` s [ms]: the machine's own stalls.

    Nothing of balbot runs in it, so a long ``max`` here (a shared VM pausing the guest) is a stall
    every graph in bench_loop sees alike, not something a node did.
    """
    late = []
    end = time.monotonic() + duration
    while time.monotonic() < end:
        start = time.monotonic()
        time.sleep(period)
        late.append((time.monotonic() - start - period) * 1e3)
    late.sort()
    return {'wakeups': len(late), 'p50_ms': round(late[len(late) // 2], 3),
            'p99_ms': round(late[int(0.99 * len(late))], 3), 'max_ms': round(late[-1], 1),
            'over_50_ms': sum(value > 50.0 for value in late)}


if __name__ == '__main__':
    print(machine_description(), sleep_overshoot())
