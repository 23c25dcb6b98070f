"""balbot_model.realtime in a child process (so the test process itself keeps its scheduling)."""

import json
import subprocess
import sys

CHILD = """
import json, os, threading, threadpoolctl, numpy
from balbot_model.realtime import request_realtime
worker = threading.Thread(target=threading.Event().wait, args=(5,), daemon=True)
worker.start()  # a thread that exists before the request, as the DDS threads do
result = request_realtime({priority}, lock_memory=False)
policies = [os.sched_getscheduler(int(t)) for t in os.listdir('/proc/self/task')]
print(json.dumps({{'scheduling': result.scheduling, 'granted': result.granted, 'detail': result.detail,
                   'fifo_threads': policies.count(os.SCHED_FIFO), 'threads': len(policies),
                   'blas_threads': [i['num_threads'] for i in threadpoolctl.threadpool_info()]}}))
"""


def child(priority):
    output = subprocess.run([sys.executable, '-c', CHILD.format(priority=priority)], capture_output=True, text=True,
                            timeout=60, check=True).stdout
    return json.loads(output.strip().splitlines()[-1])


def test_fifo_for_every_thread_and_single_threaded_blas_or_a_reason():
    result = child(10)
    assert result['blas_threads'] and set(result['blas_threads']) == {1}  # spinning BLAS workers would starve us
    if result['granted']:
        assert result['scheduling'] == 'SCHED_FIFO 10' and result['detail'] == ''
        assert result['fifo_threads'] == result['threads'] >= 2
    else:  # no privilege here: it says why and leaves the scheduling alone
        assert 'refused' in result['detail'] and result['fifo_threads'] == 0


def test_priority_zero_asks_for_nothing():
    result = child(0)
    assert result['scheduling'] == 'SCHED_OTHER' and not result['granted'] and result['fifo_threads'] == 0


LATENCY_CHILD = """
import json, os, struct
from balbot_model.realtime import CPU_LATENCY_DEVICE, request_realtime
result = request_realtime({priority}, lock_memory=False, max_wakeup_latency={latency})
held = [fd for fd in os.listdir('/proc/self/fd')
        if os.path.realpath(f'/proc/self/fd/{{fd}}') == os.path.realpath(CPU_LATENCY_DEVICE)]
try:  # the kernel's current limit: the smallest request any process holds [µs]
    with open(CPU_LATENCY_DEVICE, 'rb') as device:
        limit = struct.unpack('=i', device.read(4))[0]
except OSError:
    limit = None
print(json.dumps({{'wakeup_latency': result.wakeup_latency, 'detail': result.detail, 'held_files': len(held),
                   'limit_us': limit, 'described': result.describe()}}))
"""


def latency_child(priority, latency):
    output = subprocess.run([sys.executable, '-c', LATENCY_CHILD.format(priority=priority, latency=latency)],
                            capture_output=True, text=True, timeout=60, check=True).stdout
    return json.loads(output.strip().splitlines()[-1])


def test_a_wakeup_limit_is_held_for_the_life_of_the_process_or_refused_with_a_reason():
    result = latency_child(10, 123e-6)
    if result['wakeup_latency'] is not None:
        assert result['wakeup_latency'] == 123e-6 and 'CPU wake-up' not in result['detail']
        assert result['held_files'] == 1, 'the request ends when its file is closed: it must stay open'
        assert result['limit_us'] is not None and result['limit_us'] <= 123  # others may hold a stricter one
        assert result['described'].endswith('CPU wake-up ≤ 123 µs')
    else:  # no permission for the device (an ordinary user): it says why, and holds nothing
        assert 'CPU wake-up limit refused' in result['detail'] and result['held_files'] == 0


def test_no_wakeup_limit_without_a_priority_or_with_a_negative_latency():
    for priority, latency in ((0, 0.0), (10, -1.0), (10, None)):
        result = latency_child(priority, latency)
        assert result['wakeup_latency'] is None and result['held_files'] == 0, (priority, latency)
        assert 'CPU wake-up' not in result['described']


FREEZE_CHILD = """
import gc, json, weakref
import numpy, scipy.linalg  # start-up state of the size a node has
from balbot_model.realtime import freeze_start_up_objects
class Box:
    pass
garbage = Box(); garbage.me = garbage  # a cycle only the collector frees
gone = weakref.ref(garbage); del garbage
frozen = freeze_start_up_objects()
later = Box(); later.me = later
later_gone = weakref.ref(later); del later
walked = len(gc.get_objects())  # what a full collection walks now
gc.collect()
print(json.dumps({'frozen': frozen, 'freeze_count': gc.get_freeze_count(), 'walked': walked,
                  'start_up_garbage_freed': gone() is None, 'later_garbage_freed': later_gone() is None}))
"""


def test_start_up_objects_are_frozen_out_of_the_collector_and_later_garbage_still_collected():
    output = subprocess.run([sys.executable, '-c', FREEZE_CHILD], capture_output=True, text=True, timeout=60,
                            check=True).stdout
    result = json.loads(output.strip().splitlines()[-1])
    assert result['frozen'] == result['freeze_count'] > 20_000  # numpy and scipy alone
    assert result['walked'] < result['frozen'] / 100  # a full collection no longer walks them
    assert result['start_up_garbage_freed'], 'start-up garbage was frozen, not freed'
    assert result['later_garbage_freed'], 'the collector no longer frees what is made after the freeze'
