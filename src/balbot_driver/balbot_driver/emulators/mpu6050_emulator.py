"""An MPU-6050 register file behind smbus2.SMBus's interface, for testing imu_node.

It answers the calls :class:`balbot_driver.mpu6050.Mpu6050` makes
(``read_byte_data``, ``write_byte_data``, ``read_i2c_block_data``, ``close``)
like the chip on a Linux i2c-dev bus:

- A wrong address, or an absent chip, fails with OSError 121 (EREMOTEIO),
  the kernel's answer to a NACK.
- Registers power up as the register map says: PWR_MGMT_1 0x40 (asleep),
  WHO_AM_I 0x68, everything else 0. DEVICE_RESET restores that.
- While asleep the data registers keep their last values (zeros after
  power-up). Awake, each 14-byte burst read from ACCEL_XOUT_H first loads
  the next raw sample of ``samples`` (cycled), as if the chip had sampled;
  or, with ``source``, the sample ``source(registers)`` gives: the robot
  emulator (balbot_sim) computes it from its physics and the ranges the
  driver configured.

Switches inject faults: ``fail_reads`` makes given burst reads (numbered
from 0, counting failed ones; modulo ``fail_period`` if that is given) raise
OSError 5 (EIO) and lose that sample; ``slow_reads`` (numbered the same
way) take ``slow_read_time`` seconds, as a read does when the host stalls
in it; ``bus_down`` makes every transaction fail during [start, stop) seconds
after the first burst read. ``log`` names a JSON-lines file of all writes
and burst reads, so a test in another process can check what the driver did.

imu_node builds one in its own process with ``bus_emulator: true`` and
``emulator_scenario: <yaml>``, the YAML holding these constructor arguments.
"""

import errno
import json
import os
import struct
import time

import yaml

from balbot_driver import mpu6050 as reg
from balbot_model.file_limits import read_bytes

REGISTER_COUNT = 128


class Mpu6050Emulator:
    """Emulated MPU-6050 on one bus.

    :param address: the chip's 7-bit address (0x68 or 0x69).
    :param who_am_i: what WHO_AM_I reads (0x68 for a real MPU-6050).
    :param absent: no chip at all: every transaction NACKs.
    :param samples: raw (ax, ay, az, temp, gx, gy, gz) int16 tuples, cycled.
    :param source: instead of ``samples``, a callable taking the register file (a bytearray) and
        returning one raw sample, called at each burst read.
    :param fail_reads: burst-read numbers that fail (ints or [first, stop) pairs).
    :param fail_period: if given, read n fails when n % fail_period is in fail_reads (slow_reads alike).
    :param slow_reads: burst-read numbers that take ``slow_read_time``, as fail_reads.
    :param slow_read_time: how long a slow read takes [s].
    :param bus_down: [(start, stop)] seconds after the first burst read when everything fails.
    :param log: path of a JSON-lines transaction log, or None.
    :param clock: time source [s].
    """

    def __init__(
        self,
        address=0x68,
        who_am_i=reg.EXPECTED_WHO_AM_I,
        absent=False,
        samples=((0,) * 7,),
        source=None,
        fail_reads=(),
        fail_period=None,
        slow_reads=(),
        slow_read_time=0.0,
        bus_down=(),
        log=None,
        clock=time.monotonic,
    ):
        self.address = address
        self.who_am_i = who_am_i
        self.absent = absent
        self.samples = [tuple(int(v) for v in sample) for sample in samples]
        if not self.samples or any(len(sample) != 7 for sample in self.samples):
            raise ValueError('samples must be a non-empty list of 7 raw values (ax ay az temp gx gy gz)')
        self.source = source
        self.fail_reads = _expand(fail_reads)
        self.fail_period = fail_period
        self.slow_reads = _expand(slow_reads)
        self.slow_read_time = float(slow_read_time)
        self.bus_down = [tuple(window) for window in bus_down]
        self.clock = clock
        self.burst_reads = 0
        self.failed_transactions = 0
        self.streaming_since = None
        self._log = open(log, 'a', buffering=1) if log else None
        self.registers = bytearray(REGISTER_COUNT)
        self.reset()

    @classmethod
    def from_scenario(cls, path):
        """An emulator from a YAML file of constructor arguments.

        imu_node's ``emulator_scenario`` parameter names the file, so it is read with the size limit every
        file a parameter names has (:mod:`balbot_model.file_limits`): a ValueError names the path and the limit.
        """
        arguments = yaml.safe_load(read_bytes(path, what='emulator scenario')) or {}
        return cls(**arguments)

    def reset(self):
        """Power-on register values (also what DEVICE_RESET restores)."""
        self.registers[:] = bytes(REGISTER_COUNT)
        self.registers[reg.PWR_MGMT_1] = reg.SLEEP
        self.registers[reg.WHO_AM_I] = self.who_am_i

    @property
    def asleep(self):
        return bool(self.registers[reg.PWR_MGMT_1] & reg.SLEEP)

    # --- smbus2.SMBus interface ------------------------------------------
    def read_byte_data(self, i2c_addr, register, force=None):
        self._transaction(i2c_addr)
        return self.registers[register]

    def write_byte_data(self, i2c_addr, register, value, force=None):
        self._transaction(i2c_addr)
        self._record(op='write', reg=register, value=value)
        if register == reg.PWR_MGMT_1 and value & reg.DEVICE_RESET:
            self.reset()
        elif register not in (reg.WHO_AM_I, *range(reg.ACCEL_XOUT_H, reg.ACCEL_XOUT_H + reg.DATA_BLOCK_LENGTH)):
            self.registers[register] = value & 0xFF

    def read_i2c_block_data(self, i2c_addr, register, length, force=None):
        if register == reg.ACCEL_XOUT_H and length == reg.DATA_BLOCK_LENGTH:
            return self._burst_read(i2c_addr)
        self._transaction(i2c_addr)
        return list(self.registers[register : register + length])

    def close(self):
        if self._log is not None:
            self._log.close()
            self._log = None

    # --- internals -------------------------------------------------------
    def _burst_read(self, i2c_addr):
        number = self.burst_reads
        self.burst_reads += 1
        if self.streaming_since is None:
            self.streaming_since = self.clock()
        numbered = number % self.fail_period if self.fail_period else number
        try:
            self._transaction(i2c_addr)
            if numbered in self.fail_reads:
                self._fail(errno.EIO)
        except OSError:
            self._record(op='burst_read', number=number, ok=False)
            raise
        if not self.asleep:
            sample = self.source(self.registers) if self.source else self.samples[number % len(self.samples)]
            self.registers[reg.ACCEL_XOUT_H : reg.ACCEL_XOUT_H + reg.DATA_BLOCK_LENGTH] = struct.pack('>7h', *sample)
        if numbered in self.slow_reads:
            time.sleep(self.slow_read_time)
        self._record(op='burst_read', number=number, ok=True, asleep=self.asleep)
        return list(self.registers[reg.ACCEL_XOUT_H : reg.ACCEL_XOUT_H + reg.DATA_BLOCK_LENGTH])

    def _transaction(self, i2c_addr):
        if self.absent or i2c_addr != self.address:
            self._fail(errno.EREMOTEIO)
        if self.streaming_since is not None:
            elapsed = self.clock() - self.streaming_since
            if any(start <= elapsed < stop for start, stop in self.bus_down):
                self._fail(errno.EIO)

    def _fail(self, code):
        self.failed_transactions += 1
        raise OSError(code, os.strerror(code))

    def _record(self, **entry):
        if self._log is not None:
            self._log.write(json.dumps({'t': self.clock(), **entry}) + '\n')


def _expand(fail_reads):
    numbers = set()
    for item in fail_reads:
        if isinstance(item, (list, tuple)):
            numbers.update(range(int(item[0]), int(item[1])))
        else:
            numbers.add(int(item))
    return numbers


def read_log(path):
    """The entries of a transaction log written by an emulator."""
    with open(path) as stream:
        return [json.loads(line) for line in stream if line.strip()]
