"""qik_node as a separate process against the Qik 2s9v1 emulator on a real pty.

The expected duty cycles are computed here from Table 2's motor data, not
through balbot_model, and the CRC bytes by polynomial division
(test_driver_qik_core), so the node's bytes are checked independently.
"""

import math
import os
import signal
import time

import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from balbot_driver import qik_protocol as qp
from balbot_driver.emulators.qik_emulator import QikEmulator
from harness import (
    SteadyPublisher,
    level,
    values,
    wait_for_count,
    wait_for_status,
    wait_until,
    watch_diagnostics,
)

NODE = 'balbot_driver.qik_node'
# Run under another name: config/balbot.yaml's /**/qik_node section (the robot's wiring) would override -p.
NAME = 'qik_under_test'
WHEELS = ['left_wheel_joint', 'right_wheel_joint']
# Table 2 (A-Max 16, 9.1:1 gearhead) and the mr_struggles_v1_1 battery.
TORQUE_PER_VOLT = 0.81 * 9.1 * 5.57e-3 / 8.3  # N*m per V at stall, at the wheel
VOLTS_PER_WHEEL_SPEED = 9.1 / (1720 * 2 * math.pi / 60)  # back-EMF, V per rad/s at the wheel
BATTERY_VOLTAGE = 6.0


def duty(torque, relative_speed):
    return max(-1.0, min(1.0, (torque / TORQUE_PER_VOLT + VOLTS_PER_WHEEL_SPEED * relative_speed) / BATTERY_VOLTAGE))


def joint_message(field, left, right):
    message = JointState()
    message.name = list(WHEELS)
    setattr(message, field, [float(left), float(right)])
    return message


@pytest.fixture
def qik_emulator(tmp_path):
    emulators = []

    def make(**kwargs):
        emulator = QikEmulator(tmp_path / f'qik{len(emulators)}', **kwargs).start()
        emulators.append(emulator)
        return emulator

    yield make
    for emulator in emulators:
        emulator.stop()


def start_qik(nodes, emulator, **params):
    """qik_node on the emulator, commanded by the test's probe (so the probe is its controller_node)."""
    return nodes(NODE, name=NAME, params={'port': emulator.link, 'back_emf_feedforward': False,
                                          'controller_node': f'test_probe_{os.getpid()}', **params})


def driven(emulator):
    (m0, m0_coasting), (m1, m1_coasting) = emulator.motor_state()
    return (m0 or m1) and not (m0_coasting or m1_coasting)


def with_crc(packet):
    return bytes(packet) + bytes([qp.crc7(packet)])  # qp.crc7 is checked against long division in test_driver_qik_core


def compact_frames(m0_data, m1_data):
    """M0 forward (0x88), then M1 reverse with 128 added (0x8F), each with its CRC."""
    return with_crc([0x88, m0_data]) + with_crc([0x8F, m1_data])


def pololu_frames(m0_data, m1_data):
    """Device 12: M0 forward (0x08), then M1 forward (0x0C), each with its CRC."""
    return with_crc([0xAA, 12, 0x08, m0_data]) + with_crc([0xAA, 12, 0x0C, m1_data])


# (node parameters, emulator EEPROM before, EEPROM writes expected, expected (M0, M1) speeds, frames)
CONFIGURATIONS = {
    'compact_8bit': (
        {'crc': True},
        (9, 0, 1, 0),
        [0, 1, 0, 1],  # pwm 0 -> 1 and serial timeout 0 -> 1; shutdown-on-error is already 1
        # left: 0.01 N*m at rest -> 2.0216 V -> duty 0.33693 -> 86/255 forward on M0;
        # right: -0.03 N*m at 10 rad/s -> -5.5596 V -> -0.92659 -> 236/255 reverse on M1 (0x8E + 1).
        (86, -236),
        compact_frames,
    ),
    'pololu_7bit_swapped': (
        {'crc': True, 'protocol': 'pololu', 'device_id': 12, 'pwm_mode': 0, 'left_motor': 'M1', 'right_sign': -1},
        (12, 0, 0, 1),
        [0, 0, 1, 0],  # only shutdown-on-error 0 -> 1
        # right (M0, sign -1): +0.92659 -> 118/127 forward; left (M1): 0.33693 -> 43/127 forward.
        (118, 43),
        pololu_frames,
    ),
}


@pytest.mark.parametrize('configuration', sorted(CONFIGURATIONS))
def test_exact_bytes_for_torques_and_eeprom_written_only_when_different(nodes, probe, qik_emulator, configuration):
    node_params, eeprom, writes, speeds, frames = CONFIGURATIONS[configuration]
    emulator = qik_emulator(crc=True, parameters=eeprom)
    eight_bit = node_params.get('pwm_mode', 1) == 1
    full_scale = 255 if eight_bit else 127
    left, right = round(duty(0.01, 0.0) * full_scale), round(duty(-0.03, 10.0) * full_scale)
    sign = node_params.get('right_sign', 1)
    expected = (left, sign * right) if node_params.get('left_motor', 'M0') == 'M0' else (sign * right, left)
    assert expected == speeds  # the hand-computed numbers in CONFIGURATIONS

    probe.subscribe('motor_voltage', JointState)
    node = start_qik(nodes, emulator, back_emf_feedforward=True, **node_params)
    speed = SteadyPublisher(probe, JointState, 'joint_states', lambda: joint_message('velocity', 0.0, 10.0), 50)
    torque = SteadyPublisher(probe, JointState, 'wheel_torque', lambda: joint_message('effort', 0.01, -0.03), 100)
    wait_until(lambda: emulator.motor_state() == ((speeds[0], False), (speeds[1], False)), what='commanded speeds')
    data_bytes = [abs(s) - 128 if abs(s) > 127 else abs(s) for s in speeds]  # 236 is 0x8F + 1 with 108
    assert frames(*data_bytes) in bytes(emulator.raw_received)
    assert emulator.eeprom_writes == writes
    assert emulator.parameters[1:] == [node_params.get('pwm_mode', 1), 1, 1]
    # What it wrote, as each wheel's terminal voltage in its forward sense: the quantized duty of the battery.
    volts = [left / full_scale * BATTERY_VOLTAGE, right / full_scale * BATTERY_VOLTAGE]
    written = wait_until(lambda: next((m for _, m in reversed(probe.received('motor_voltage'))
                                       if list(m.name) == WHEELS and m.effort[0] != 0.0), None),
                         what='motor_voltage of a driven command')
    assert list(written.effort) == pytest.approx(volts, abs=1e-12)
    torque.stop()
    speed.stop()
    assert node.stop() == 0
    assert emulator.motor_state() == ((0, True), (0, True))  # coasts on shutdown

    queries = len([p for p in emulator.packets if p.command == 0x83])
    start_qik(nodes, emulator, **node_params)
    wait_until(lambda: len([p for p in emulator.packets if p.command == 0x83]) >= queries + 3, what='second start-up')
    time.sleep(0.3)
    assert emulator.eeprom_writes == writes  # read again, nothing written: they match now


def test_motors_brake_within_cmd_timeout_after_commands_cease(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    start_qik(nodes, emulator, cmd_timeout=0.05)
    torque = SteadyPublisher(probe, JointState, 'wheel_torque', lambda: joint_message('effort', 0.01, 0.01), 100)
    wait_until(lambda: driven(emulator), what='motors driven')
    time.sleep(0.3)
    last_command = torque.stop()
    wait_until(lambda: emulator.motor_state() == ((0, False), (0, False)), timeout=2.0, what='brake')
    time.sleep(0.2)
    after = [(t, motor, s) for t, motor, s in emulator.motor_packets(since=last_command)]
    first_brake = next(t for t, motor, s in after if s == 0 and motor == 1)
    latency = first_brake - last_command
    print(f'brake {latency * 1000:.1f} ms after the last wheel_torque (cmd_timeout 50 ms)')
    assert latency < 0.05 + 0.25  # generous functional deadline; the measured value is printed
    assert all(s == 0 for t, _, s in after if t >= first_brake)  # and they stay braked


def test_non_finite_torque_brakes_at_once_and_is_counted(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    watch_diagnostics(probe)
    start_qik(nodes, emulator)
    effort = [0.01]
    torque = SteadyPublisher(probe, JointState, 'wheel_torque', lambda: joint_message('effort', effort[0], 0.01), 100)
    wait_until(lambda: driven(emulator), what='motors driven')
    effort[0] = math.nan
    wait_until(lambda: emulator.motor_state() == ((0, False), (0, False)), timeout=2.0, what='brake on NaN')
    time.sleep(0.3)
    assert emulator.motor_state() == ((0, False), (0, False))  # NaN keeps arriving: stays braked
    status = wait_for_count(probe, NAME, 'rejected_non_finite_effort', 6)
    assert level(status) == 1
    effort[0] = 0.01
    wait_until(lambda: driven(emulator), what='driven again')
    torque.stop()


def test_a_torque_without_both_wheels_or_with_extra_efforts_brakes_and_is_counted(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    watch_diagnostics(probe)
    start_qik(nodes, emulator)
    bad = [None]

    def command():
        if bad[0] is None:
            return joint_message('effort', 0.01, 0.01)
        return JointState(name=bad[0][0], effort=bad[0][1])

    torque = SteadyPublisher(probe, JointState, 'wheel_torque', command, 100)
    for case in ((['left_wheel_joint'], [0.01]), (list(WHEELS), [0.01, 0.01, 0.01])):
        bad[0] = None
        wait_until(lambda: driven(emulator), what='motors driven')
        bad[0] = case
        wait_until(lambda: emulator.motor_state() == ((0, False), (0, False)), timeout=2.0,
                   what=f'brake on {case}')
    wait_for_count(probe, NAME, 'rejected_bad_names', 6)
    torque.stop()


def test_bytes_that_are_no_message_are_counted_and_do_not_brake(nodes, probe, qik_emulator):
    """A serialized publisher on each input: counted per input; the controller's commands still drive."""
    from rclpy.qos import qos_profile_sensor_data

    emulator = qik_emulator()
    watch_diagnostics(probe)
    start_qik(nodes, emulator)
    torque = SteadyPublisher(probe, JointState, 'wheel_torque', lambda: joint_message('effort', 0.01, 0.01), 100)
    wait_until(lambda: driven(emulator), what='motors driven')
    garbage = {reason: probe.node.create_publisher(JointState, topic, qos_profile_sensor_data)
               for topic, reason in (('wheel_torque', 'torque_undecodable'),
                                     ('joint_states', 'joint_states_undecodable'), ('state', 'state_undecodable'))}

    def counted_all():  # best effort: keep sending until each input has counted some
        for publisher in garbage.values():
            publisher.publish(b'\x00\x01\x00\x00\xff\xff\xff\x7f no JointState')  # any bytes
        reported = values(latest_qik_status(probe))
        return all(int(reported.get(f'rejected_{reason}', 0)) >= 3 for reason in garbage)

    wait_until(counted_all, 20.0, lambda: f'qik_node counting each of {list(garbage)}: '
                                          f'{values(latest_qik_status(probe))}')
    reported = values(latest_qik_status(probe))
    # Not taken for a bad command (those brake): the bytes never reach the command's checks.
    assert not any(key in reported for key in ('rejected_bad_names', 'rejected_non_finite_effort')), reported
    wait_until(lambda: driven(emulator), what='motors driven by the good commands')
    torque.stop()


def latest_qik_status(probe):
    return wait_for_status(probe, NAME, lambda status: True)


def test_recovers_after_the_port_is_closed_and_reopened(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    watch_diagnostics(probe)
    node = start_qik(nodes, emulator)
    torque = SteadyPublisher(probe, JointState, 'wheel_torque', lambda: joint_message('effort', 0.01, -0.01), 100)
    wait_until(lambda: driven(emulator), what='motors driven')
    writes = list(emulator.eeprom_writes)

    emulator.unplug()
    status = wait_for_status(probe, NAME, lambda s: level(s) == 2, what='port loss reported')
    assert 'motors treated as stopped' in status.message  # 'lost ...', then 'cannot open ...' while away
    assert f'lost {emulator.link} at 38400 baud' in node.output()
    time.sleep(0.5)
    plugged = time.monotonic()  # before plug(): the node may reconnect and brake before this line runs again
    emulator.plug()
    wait_until(lambda: any(s != 0 for _, _, s in emulator.motor_packets(since=plugged)), what='driving after replug')
    assert any(p.command == 0x81 and p.time >= plugged for p in emulator.packets)  # handshake again
    # Brake first: the first speed packet for each motor after the replug is a zero. By order, not by
    # time: under load the emulator reads the brake and the first drive in one chunk, at one time.
    after_replug = emulator.motor_packets(since=plugged)
    brake = after_replug[:2]
    assert {motor for _, motor, _ in brake} == {0, 1} and all(s == 0 for _, _, s in brake), after_replug[:4]
    assert emulator.eeprom_writes == writes
    # The port's ERROR is gone. (Line noise counted on the way, e.g. a late reply under load, may leave a
    # WARN for its count: that is the node reporting honestly, not a failed recovery.)
    # At least two connections: under load a first handshake after the replug may time out and be retried.
    status = wait_for_status(probe, NAME, lambda s: level(s) < 2 and int(values(s).get('connections', 0)) >= 2,
                             what='the port error cleared after a second connection')
    assert 'motors treated as stopped' not in status.message, status.message
    torque.stop()
    assert node.alive()


def test_error_byte_bits_are_decoded_into_diagnostics(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    watch_diagnostics(probe)
    start_qik(nodes, emulator, error_poll_period=0.5)
    wait_for_status(probe, NAME, lambda s: 'firmware_version' in values(s), what='connected')
    emulator.inject_error(0x38)  # data overrun, frame error, CRC error
    status = wait_for_status(probe, NAME, lambda s: level(s) == 1, what='error byte reported')
    assert status.message == 'Qik error byte 0x38: data_overrun, frame_error, crc_error'
    found = values(status)
    assert (found['qik_error_data_overrun'], found['qik_error_frame_error'], found['qik_error_crc_error']) == (
        '1',
        '1',
        '1',
    )
    assert 'qik_error_timeout' not in found and 'qik_error_format_error' not in found
    assert emulator.error_byte == 0  # the poll read and so cleared it


def test_silent_qik_gives_a_clear_error_and_is_retried(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    emulator.answering = False
    watch_diagnostics(probe)
    node = start_qik(nodes, emulator)
    status = wait_for_status(probe, NAME, lambda s: level(s) == 2, what='error reported')
    assert f'no firmware version from the Qik on {emulator.link} at 38400 baud' in status.message
    assert node.alive()
    emulator.answering = True
    wait_for_status(probe, NAME, lambda s: values(s).get('firmware_version') == '2', what='connected')
    assert 'no firmware version from the Qik' in node.output()


def test_qik_watchdog_stops_the_motors_when_the_node_dies(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    node = start_qik(nodes, emulator)
    torque = SteadyPublisher(probe, JointState, 'wheel_torque', lambda: joint_message('effort', 0.01, 0.01), 100)
    wait_until(lambda: driven(emulator), what='motors driven')
    with emulator.lock:  # a timeout before the first command (a slow start) set the bit already: start afresh
        emulator.error_history = 0
    node.kill()  # SIGKILL: no coast, no brake from the node
    killed = time.monotonic()
    wait_until(lambda: emulator.error_history & 0x80, timeout=2.0, what='Qik serial timeout')
    assert emulator.motor_state() == ((0, False), (0, False))
    assert time.monotonic() - killed < 1.0  # the configured 0.262 s watchdog, not the 8 min maximum
    torque.stop()


def test_runtime_parameter_changes_are_validated(nodes, probe, qik_emulator):
    emulator = qik_emulator()
    start_qik(nodes, emulator)
    torque = SteadyPublisher(probe, JointState, 'wheel_torque', lambda: joint_message('effort', 0.01, 0.01), 100)
    wait_until(lambda: emulator.motor_state()[0] == (86, False), what='86/255 at 6 V')

    def set_battery(voltage):
        parameter = Parameter(
            name='battery_voltage', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=voltage)
        )
        return probe.call(SetParameters, f'/{NAME}/set_parameters', SetParameters.Request(parameters=[parameter]))

    refused = set_battery(20.0).results[0]
    assert not refused.successful and 'supply range' in refused.reason
    assert set_battery(12.0).results[0].successful
    wait_until(lambda: emulator.motor_state()[0] == (43, False), what='half the duty at 12 V')
    torque.stop()


def test_out_of_range_parameter_stops_the_start_with_a_clear_message(nodes):
    node = nodes(NODE, name=NAME, params={'port': '/nonexistent', 'baud': 57600})
    wait_until(lambda: not node.alive(), timeout=20.0, what='exit')
    assert node.stop(signal.SIGINT) == 1
    assert 'baud must be 1200-38400' in node.log_path.read_text()
