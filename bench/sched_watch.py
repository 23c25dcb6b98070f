"""What the kernel's real-time limits did while something else ran (issue 14).

    python3 bench/sched_watch.py [SECONDS]     # as root, debugfs mounted; beside bench_loop.py

It runs for SECONDS (default: until SIGTERM or SIGINT), then reports.

Every 10 ms it reads the scheduler's debug file (``/sys/kernel/debug/sched/debug``)
and counts the samples in which, on any CPU,

* a deadline entity was queued (``dl_rq[cpu].dl_nr_running`` > 0). Nothing
  of balbot's uses SCHED_DEADLINE, so on kernels from 6.12 on this is the
  *fair server*: when SCHED_FIFO tasks leave normal tasks (the recorder, a
  watching probe) no CPU time, it runs them ahead of the FIFO tasks for up
  to ``fair_server/cpu*/runtime`` (50 ms by default) per second;
* real-time tasks were throttled (``rt_rq[cpu].rt_throttled``: the
  ``sched_rt_runtime_us`` limit, 95 % of each second by default).

It prints the counts, the largest ``rt_time`` seen (real-time CPU time in the
current period, ms) and its own CPU time, as one JSON line. It does not
say which task waited: it says whether the kernel took the CPUs from the
FIFO loop at all. Mount debugfs with ``mount -t debugfs none /sys/kernel/debug``.
"""

import json
import re
import signal
import sys
import time

DEBUG_FILE = '/sys/kernel/debug/sched/debug'
PERIOD = 0.01  # s
RT_RQ = re.compile(r'rt_rq\[(\d+)\]:/\n\s+\.rt_nr_running\s+:\s+\d+\n\s+\.rt_throttled\s+:\s+(\d+)\n'
                   r'\s+\.rt_time\s+:\s+([\d.]+)')
DL_RQ = re.compile(r'dl_rq\[(\d+)\]:\n\s+\.dl_nr_running\s+:\s+(\d+)')


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    duration = float(argv[0]) if argv else float('inf')
    stopped = []
    for stop in (signal.SIGTERM, signal.SIGINT):
        signal.signal(stop, lambda *_: stopped.append(True))
    try:
        open(DEBUG_FILE).close()
    except OSError as error:
        sys.exit(f'sched_watch: cannot read {DEBUG_FILE} ({error}); needs root and a mounted debugfs')
    samples = deadline_queued = rt_throttled = 0
    rt_time_max = 0.0
    cpu_start, end = time.process_time(), time.monotonic() + duration
    while time.monotonic() < end and not stopped:
        with open(DEBUG_FILE) as debug:
            text = debug.read()
        samples += 1
        deadline_queued += any(int(count) > 0 for _, count in DL_RQ.findall(text))
        rt = RT_RQ.findall(text)
        rt_throttled += any(throttled != '0' for _, throttled, _ in rt)
        rt_time_max = max([rt_time_max] + [float(ms) for _, _, ms in rt])
        time.sleep(PERIOD)
    print(json.dumps({'samples': samples, 'deadline_queued': deadline_queued, 'rt_throttled': rt_throttled,
                      'rt_time_max_ms': rt_time_max, 'own_cpu_s': round(time.process_time() - cpu_start, 2)}))


if __name__ == '__main__':
    main()
