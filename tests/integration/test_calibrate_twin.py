"""calibrate on a recording of the twin held still: it recovers the sim's own IMU statistics.

The sim draws its IMU noise from the parameter set (§6.1, A.2): a pitch-rate
offset of 2.87 °/s drifting at 0.00016 °/s², white rate noise of 0.1 °/s
per axis, and accelerometer noise of g·sqrt(0.342 deg²) per axis, which
gives the accelerometer tilt that variance. The calibrated set then runs the
sim and the estimator.
"""

import json
import math
import signal

import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState

from balbot_analysis.calibrate import main as calibrate_main
from balbot_model import interface, params
from harness import wait_for_count, watch_diagnostics

RECORD = 20.0  # s of held IMU samples (the twin's time): 4000 at 200 Hz
TILT = 3.0  # deg, the angle the twin is held at
# The held twin runs 4x faster than the clock: its 20 s in 5 s, 800 samples a second to the recorder.
# The statistics depend on the 4000 samples, not on the wall time they took.
SPEED = 4.0
ROBOT = params.load('mr_struggles_v1_1')


def test_calibrate_recovers_the_twins_imu_noise(nodes, probe, tmp_path):
    probe.subscribe('imu/data_raw', Imu)
    bag = tmp_path / 'held'
    recorder = nodes(
        'balbot_analysis.recorder_node',
        params={'output': str(bag), 'topics': ['imu/data_raw'], 'discovery_period': 0.2},
    )
    sim = nodes(
        'balbot_sim.sim_node',
        params={'hold_time': -1.0, 'seed': 11, 'initial_state': [0.0, math.radians(TILT), 0.0, 0.0],
                'real_time_factor': SPEED},
    )
    watch_diagnostics(probe)
    probe.wait_for('imu/data_raw', 1, timeout=30)
    # The recorder's own count, not the probe's: the recorder joins the topic up to a discovery period
    # later than the probe, and at 4x that once cost the bag 0.7 s of the twin's time (19.3 of 20 s).
    wanted = int((RECORD + 1.0) * 200)
    wait_for_count(probe, 'recorder', f'{interface.KEY_RECORDED_MESSAGES}/imu/data_raw', wanted,
                   timeout=RECORD / SPEED + 30)
    sim.stop()
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()

    output = tmp_path / 'calibrated.yaml'
    assert calibrate_main([str(bag), '-o', str(output), '--still-angle', str(TILT)]) == 0
    summary = json.loads((tmp_path / 'calibrated_calibration' / 'calibration.json').read_text())
    samples = summary['samples']
    assert samples > RECORD * 190

    # Offset: the mean over the recording holds the drift at its middle (a second or so of sim time before the
    # first recorded sample changes it by 0.0002 deg/s); standard error 0.1/sqrt(4000) = 0.0016 deg/s.
    (segment,) = summary['segments']
    assert segment['end_s'] > RECORD
    middle = (segment['start_s'] + segment['end_s']) / 2
    expected_y = ROBOT.sensors.gyro_rate_offset + ROBOT.sensors.gyro_drift_rate * middle
    offsets = summary['gyro_offset_rad_s']
    assert math.degrees(offsets[1]) == pytest.approx(math.degrees(expected_y), abs=0.01)
    assert math.degrees(offsets[0]) == pytest.approx(0.0, abs=0.01)
    assert math.degrees(offsets[2]) == pytest.approx(0.0, abs=0.01)
    noise = np.degrees(summary['gyro_noise_std_rad_s'])
    assert noise == pytest.approx([math.degrees(ROBOT.sensors.gyro_noise_std)] * 3, rel=0.05)

    # Accelerometer tilt error: zero mean (no bias in the sim), the set's variance (relative standard error 2 %).
    accel = summary['accel_angle_error']
    assert accel['mean_deg'] == pytest.approx(0.0, abs=0.05)
    assert accel['variance_rad2'] == pytest.approx(ROBOT.sensors.accel_angle_variance, rel=0.1)

    # The calibrated set drives the sim and the estimator directly.
    calibrated = params.load(output)
    assert calibrated.estimator.angle_measurement_variance == pytest.approx(accel['variance_rad2'], rel=1e-5)
    probe.subscribe('state', JointState)
    nodes('balbot_sim.sim_node', params={'parameter_set': str(output), 'hold_time': -1.0})
    nodes('balbot_estimator.kalman_node', params={'parameter_set': str(output)})
    states = probe.wait_for('state', 50, timeout=60)
    assert all(math.isfinite(m.position[1]) for _, m in states)
