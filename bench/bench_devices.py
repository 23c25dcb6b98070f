"""The time the robot's devices impose on the loop, through the drivers' own device code (issue 25).

    ./balbot run python bench/bench_devices.py [--transactions 500] [--out bench/results/devices.json]

The emulated robot (:class:`balbot_sim.robot_emulator.RobotEmulator`) in this
process, its devices reached as the drivers reach them: the MPU-6050's
14-byte burst through :class:`~balbot_driver.emulators.i2c_socket.SocketBus`
and :meth:`~balbot_driver.mpu6050.Mpu6050.read_sample` (imu_node's read), the
encoder board's ``e`` over a pty with :func:`~balbot_driver.encoder_protocol.request_counts`
(encoder_node's poll), and a Qik command pair (both motors, qik_node's
``set_speeds``) from its write until the emulated motor's voltage changed.

Each figure is given beside its floor, the bytes' time on the wire at the
line's rate (the bus clock for I2C), measured in the same run as the
driver-side time; ``ratio`` is measured / floor. What is above the floor
here is this machine's: the pty and socket hops and the emulator's threads
(on the robot it is the UART's and the kernel's instead).
"""

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import serial
from machine import machine_description

from balbot_driver import qik_protocol as qp
from balbot_driver.emulators.i2c_socket import READ_BLOCK, SocketBus, transfer_bits
from balbot_driver.encoder_protocol import READ_ENCODERS, format_counts, request_counts
from balbot_driver.mpu6050 import DATA_BLOCK_LENGTH, Mpu6050, Mpu6050Settings
from balbot_driver.qik_device import QikDevice
from balbot_model import params
from balbot_sim.robot_emulator import DevicePaths, Lines, RobotEmulator

BITS_PER_BYTE = 10  # 8N1


def percentiles(samples):
    ordered = sorted(samples)
    return {'p50_ms': round(statistics.median(ordered) * 1e3, 3),
            'p99_ms': round(ordered[int(0.99 * (len(ordered) - 1))] * 1e3, 3),
            'max_ms': round(ordered[-1] * 1e3, 3), 'samples': len(ordered)}


def with_floor(samples, floor):
    figures = percentiles(samples)
    return {**figures, 'wire_ms': round(floor * 1e3, 3), 'ratio_p50': round(figures['p50_ms'] / (floor * 1e3), 2)}


def i2c_burst(emulator, count):
    chip = Mpu6050(SocketBus(emulator.i2c.path), 0x68, Mpu6050Settings(), sleep=lambda seconds: None)
    chip.setup()
    times = []
    for _ in range(count):
        started = time.monotonic()
        chip.read_sample()
        times.append(time.monotonic() - started)
    return with_floor(times, transfer_bits(READ_BLOCK, DATA_BLOCK_LENGTH) / emulator.i2c.clock_hz)


def encoder_poll(emulator, count, baud):
    port = serial.Serial(emulator.encoders.link, baud, timeout=0.05)
    times, lengths = [], []
    for _ in range(count):
        started = time.monotonic()
        line, _ = request_counts(port)
        times.append(time.monotonic() - started)
        lengths.append(len(line))
    reply = round(statistics.median(lengths))
    longest = len(format_counts(-2**31, -2**31))  # two 32-bit counts at their end: the longest reply
    return {**with_floor(times, (len(READ_ENCODERS) + reply) * BITS_PER_BYTE / baud), 'reply_bytes': reply,
            'longest_reply_wire_ms': round((len(READ_ENCODERS) + longest) * BITS_PER_BYTE / baud * 1e3, 3)}


def qik_command(emulator, count):
    port = serial.Serial(emulator.qik.link, qp.MAX_BAUD, timeout=0.2)
    device = QikDevice(port)
    device.autobaud()
    device.firmware_version()
    device.configure({qp.PARAM_PWM: 1})
    writes, effective = [], []
    for index in range(count):
        speed = 50 + index % 100  # a new speed every time, so that its arrival shows
        started = time.monotonic()
        device.set_speeds((speed, speed))
        writes.append(time.monotonic() - started)
        wanted = speed / 255 * emulator.robot.drive.battery_voltage
        while not math.isclose(emulator.wheel_voltages()[1] or 0.0, wanted):
            time.sleep(20e-6)
        effective.append(time.monotonic() - started)
    wire = 2 * 2 * BITS_PER_BYTE / qp.MAX_BAUD  # two commands of two bytes
    return {'write': percentiles(writes), 'until_the_second_motor': with_floor(effective, wire)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--transactions', type=int, default=500)
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'devices.json')
    arguments = parser.parse_args(argv)
    robot = params.load('mr_struggles_v1_1')
    results = {'machine': machine_description(), 'transactions': arguments.transactions}
    for clock in (100e3, 400e3):
        with tempfile.TemporaryDirectory() as folder:
            paths = DevicePaths(f'{folder}/qik', f'{folder}/encoders', f'{folder}/i2c.sock')
            # A wheel 3.4 turns out (a run's travel): counts of four digits, a reply of 11 bytes.
            with RobotEmulator(robot, [21.5, 0.0, 0.0, 0.0], paths, lines=Lines(i2c_clock_hz=clock)) as emulator:
                results[f'i2c_burst_{clock / 1e3:g}khz'] = i2c_burst(emulator, arguments.transactions)
                if clock == 400e3:
                    results['encoder_poll_57600'] = encoder_poll(emulator, arguments.transactions, 57600)
                    results['qik_pair_38400'] = qik_command(emulator, arguments.transactions)
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text(json.dumps(results, indent=2) + '\n')
    json.dump(results, sys.stdout, indent=2)
    print()


if __name__ == '__main__':
    main()
