"""imu_node as a separate process on the emulated MPU-6050 register file.

The node builds the emulator in its own process (``bus_emulator: true``)
from a scenario YAML written here; the emulator logs every register write
and burst read to a file this test reads back.
"""

import math
import signal
import time

import pytest
import yaml
from sensor_msgs.msg import Imu

from balbot_driver.emulators.mpu6050_emulator import read_log
from harness import level, values, wait_for_count, wait_for_status, wait_until, watch_diagnostics

NODE = 'balbot_driver.imu_node'
NAME = 'imu_under_test'  # not imu_node: the robot's /**/imu_node section would override -p
G = 9.80665
# gyro range [deg/s], accel range [g], GYRO_CONFIG, ACCEL_CONFIG, LSB per deg/s, LSB per g (RM-MPU-6000A)
RANGES = [
    (250, 2, 0x00, 0x00, 131.0, 16384),
    (500, 4, 0x08, 0x08, 65.5, 8192),
    (1000, 8, 0x10, 0x10, 32.75, 4096),
    (2000, 16, 0x18, 0x18, 16.375, 2048),
]
# mr_struggles_v1_1: gyro noise 0.1 deg/s -> (0.1 pi/180)^2; accel tilt variance 0.342 deg^2 -> (9.81 sqrt(var))^2
GYRO_VARIANCE = 3.046174e-6
ACCEL_VARIANCE = 0.0100258


def scenario(tmp_path, name='scenario', **arguments):
    log = tmp_path / f'{name}.jsonl'
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump({'log': str(log), **arguments}))
    return {'bus_emulator': True, 'emulator_scenario': str(path)}, log


def writes(log):
    return [(entry['reg'], entry['value']) for entry in read_log(log) if entry['op'] == 'write']


def gyro_z_index(message, offset=0.0):
    """The sample number encoded as raw gyro z at +-250 deg/s (131 LSB per deg/s)."""
    return math.degrees(message.angular_velocity.z) * 131 + offset


@pytest.mark.parametrize('gyro_range, accel_range, gyro_config, accel_config, gyro_lsb, accel_lsb', RANGES)
def test_register_setup_and_scaling_per_range(
    nodes, probe, tmp_path, gyro_range, accel_range, gyro_config, accel_config, gyro_lsb, accel_lsb
):
    # -0.5 g, 0, +1 g; 80 deg/s, -40 deg/s, 0 -- in this range's raw counts
    raw = [int(-0.5 * accel_lsb), 0, accel_lsb, -521, int(80 * gyro_lsb), int(-40 * gyro_lsb), 0]
    emulator, log = scenario(tmp_path, samples=[raw])
    probe.subscribe('imu/data_raw', Imu)
    settings = {'gyro_range': gyro_range, 'accel_range': accel_range, 'dlpf': 3, 'sample_rate_divider': 4}
    node = nodes(NODE, name=NAME, params={**emulator, **settings})
    messages = [message for _, message in probe.wait_for('imu/data_raw', count=5)]
    first = messages[0]
    accel = first.linear_acceleration
    gyro = first.angular_velocity
    assert (accel.x, accel.y, accel.z) == pytest.approx((-4.903325, 0.0, 9.80665))
    assert (gyro.x, gyro.y, gyro.z) == pytest.approx((1.3962634, -0.6981317, 0.0))
    assert first.header.frame_id == 'imu_link'
    assert first.orientation_covariance[0] == -1.0
    assert list(first.angular_velocity_covariance) == pytest.approx(
        [GYRO_VARIANCE, 0, 0, 0, GYRO_VARIANCE, 0, 0, 0, GYRO_VARIANCE]
    )
    assert list(first.linear_acceleration_covariance) == pytest.approx(
        [ACCEL_VARIANCE, 0, 0, 0, ACCEL_VARIANCE, 0, 0, 0, ACCEL_VARIANCE]
    )
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in messages]
    assert stamps[0] > 0 and all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    assert node.stop() == 0
    # reset, wake on the PLL gyro clock, divider 4 (200 Hz), DLPF 3, the two ranges
    assert writes(log) == [(0x6B, 0x80), (0x6B, 0x01), (0x19, 4), (0x1A, 3), (0x1B, gyro_config), (0x1C, accel_config)]


def test_wrong_chip_and_absent_chip_give_clear_errors_naming_bus_and_address(nodes, probe, tmp_path):
    other_chip, other_log = scenario(tmp_path, 'other', who_am_i=0x70)  # an MPU-6500 answers
    nobody, _ = scenario(tmp_path, 'nobody', address=0x68)
    probe.subscribe('imu/data_raw', Imu)
    watch_diagnostics(probe)
    wrong = nodes(NODE, name='wrong_imu', params={**other_chip, 'bus': 3})
    absent = nodes(NODE, name='absent_imu', params={**nobody, 'address': 0x69})
    status = wait_for_status(probe, 'wrong_imu', lambda s: level(s) == 2, what='wrong chip reported')
    assert status.message == (
        'the chip on /dev/i2c-3 (emulated) address 0x68 is not an MPU-6050: WHO_AM_I (0x75) reads 0x70, expected 0x68'
    )
    status = wait_for_status(probe, 'absent_imu', lambda s: level(s) == 2, what='absence reported')
    assert status.message.startswith('no MPU-6050 answers on /dev/i2c-1 (emulated) address 0x69')
    assert 'Remote I/O error' in status.message
    time.sleep(1.0)
    assert probe.received('imu/data_raw') == []
    assert wrong.alive() and absent.alive()
    assert 'is not an MPU-6050' in wrong.output()
    assert writes(other_log) == []  # identity is checked before anything is written


def test_io_errors_are_retried_and_no_bad_sample_is_published(nodes, probe, tmp_path):
    samples = [[0, 0, 16384, 0, 0, 0, k] for k in range(1, 6001)]  # gyro z carries the read number + 1 (30 s)
    failing = {10, 11, 12, 50}  # of every 100 reads, whenever discovery lets the probe in
    emulator, log = scenario(tmp_path, samples=samples, fail_reads=sorted(failing), fail_period=100)
    probe.subscribe('imu/data_raw', Imu)
    watch_diagnostics(probe)
    node = nodes(NODE, name=NAME, params=emulator)
    wait_until(lambda: len(probe.received('imu/data_raw')) > 300, what='300 samples')
    received = [gyro_z_index(message) for _, message in probe.received('imu/data_raw')]
    numbers = [round(value) - 1 for value in received]  # burst read number = raw value - 1
    assert all(abs(value - round(value)) < 1e-6 for value in received)  # every sample exactly as the chip gave it
    assert not failing & {number % 100 for number in numbers}  # nothing was published for a failed read
    assert all(b > a for a, b in zip(numbers, numbers[1:], strict=False))  # no repeats, no zeros (-1)
    good = {n for n in range(numbers[0], numbers[-1] + 1) if n % 100 not in failing}
    assert len(good) > 250 and numbers[-1] - numbers[0] > 200  # at least two rounds of failures in view
    assert len(set(numbers) & good) >= 0.95 * len(good)  # the rest arrived (best-effort DDS may drop a few)
    status = wait_for_count(probe, NAME, 'rejected_io_error', 12)
    assert level(status) == 1  # rejections are a warning; the node keeps going
    assert node.stop() == 0
    reads = [entry for entry in read_log(log) if entry['op'] == 'burst_read']
    assert {entry['number'] % 100 for entry in reads if not entry['ok']} == failing



def test_a_read_slower_than_max_read_time_is_dropped_as_late(nodes, probe, tmp_path):
    """A read the host stalled in has no known latch time: never published, counted as late_read."""
    samples = [[0, 0, 16384, 0, 0, 0, k] for k in range(1, 6001)]  # gyro z carries the read number + 1
    slow = {20, 70}  # of every 100 reads
    emulator, log = scenario(tmp_path, samples=samples, slow_reads=sorted(slow), fail_period=100,
                             slow_read_time=0.02)  # 20 ms against max_read_time's 3 ms
    probe.subscribe('imu/data_raw', Imu)
    watch_diagnostics(probe)
    node = nodes(NODE, name=NAME, params=emulator)
    wait_until(lambda: len(probe.received('imu/data_raw')) > 300, what='300 samples')
    numbers = {round(gyro_z_index(message)) - 1 for _, message in probe.received('imu/data_raw')}
    assert not slow & {number % 100 for number in numbers}  # nothing was published for a slow read
    assert len({n for n in numbers if n % 100 in (19, 21, 69, 71)}) >= 4  # their neighbours were
    status = wait_for_count(probe, NAME, 'rejected_late_read', 4)
    assert level(status) == 1  # a warning: the node keeps going
    assert int(values(status).get('rejected_io_error', 0)) == 0  # a stall is not a bus fault
    assert node.stop() == 0
    reads = [entry for entry in read_log(log) if entry['op'] == 'burst_read']
    assert all(entry['ok'] for entry in reads)

def test_sustained_failure_is_an_error_state_then_set_up_again(nodes, probe, tmp_path):
    emulator, log = scenario(tmp_path, bus_down=[[0.5, 4.0]])  # long enough for 1 Hz diagnostics to see it
    probe.subscribe('imu/data_raw', Imu)
    watch_diagnostics(probe)
    node = nodes(NODE, name=NAME, params={**emulator, 'io_error_timeout': 0.2})
    status = wait_for_status(probe, NAME, lambda s: level(s) == 2, what='error state')
    assert 'reads failing' in status.message or 'no MPU-6050 answers' in status.message
    recovered = wait_for_status(probe, NAME, lambda s: level(s) < 2, what='recovered')
    before = len(probe.received('imu/data_raw'))
    wait_until(lambda: len(probe.received('imu/data_raw')) > before + 20, what='publishing again')
    assert int(values(recovered)['rejected_io_error']) >= 1
    resets = [entry for entry in read_log(log) if entry['op'] == 'write' and entry['reg'] == 0x6B]
    assert [entry['value'] for entry in resets] == [0x80, 0x01, 0x80, 0x01]  # set up again after the outage
    assert node.alive()


def test_gyro_calibration_publishes_nothing_until_the_offset_is_known(nodes, probe, tmp_path):
    # gyro x at 376 or 377 LSB (2.87 deg/s, §6.1's offset), gyro z counting the samples 0, 1, 2, ...
    samples = [[0, 0, 16384, 0, 376 + k % 2, 0, k] for k in range(2000)]
    emulator, _ = scenario(tmp_path, samples=samples)
    probe.subscribe('imu/data_raw', Imu)
    watch_diagnostics(probe)
    # 400 samples (2 s) outlast discovery, so anything published while calibrating would be seen.
    # The offset arithmetic below needs reads 0..399 to be the batch: a read the host stalls in for more
    # than the default max_read_time (3 ms) would be dropped as late and shift the batch by one (CI, once).
    # Lateness has its own test; here it is set out of reach.
    settings = {'calibration_samples': 400, 'calibration_max_std': 0.05, 'max_read_time': 1.0}
    nodes(NODE, name=NAME, params={**emulator, **settings})
    messages = [message for _, message in probe.wait_for('imu/data_raw', count=20)]
    offset_z = sum(range(400)) / 400  # 199.5 LSB
    numbers = [gyro_z_index(message, offset=offset_z) for message in messages]
    assert all(abs(number - round(number)) < 1e-6 for number in numbers), f'not reads minus 199.5 LSB: {numbers}'
    assert min(numbers) >= 400  # samples 0..399 went into the offset only
    assert all(abs(math.degrees(m.angular_velocity.x) * 131) == pytest.approx(0.5) for m in messages)
    status = wait_for_status(probe, NAME, lambda s: 'gyro_offset_deg_s' in values(s), what='offset')
    assert values(status)['gyro_offset_deg_s'] == f'{376.5 / 131:.3f} 0.000 {199.5 / 131:.3f}'


def test_out_of_range_parameter_stops_the_start_with_a_clear_message(nodes, tmp_path):
    emulator, _ = scenario(tmp_path)
    node = nodes(NODE, name=NAME, params={**emulator, 'gyro_range': 300})
    wait_until(lambda: not node.alive(), timeout=20.0, what='exit')
    assert node.stop(signal.SIGINT) == 1
    assert 'gyro_range must be one of [250, 500, 1000, 2000] deg/s, got 300' in node.log_path.read_text()
