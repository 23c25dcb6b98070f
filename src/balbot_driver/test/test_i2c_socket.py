"""The I2C bus across a process boundary: the MPU-6050 driver against a register file behind a socket."""

import errno

import pytest

from balbot_driver.emulators.i2c_socket import BusServer, SocketBus
from balbot_driver.emulators.mpu6050_emulator import Mpu6050Emulator
from balbot_driver.mpu6050 import Mpu6050, Mpu6050Error, Mpu6050Settings

SAMPLE = (100, -200, 16384, 0, 131, -262, 393)  # raw words: 1 g on z, 1 and -2 deg/s on x and y


@pytest.fixture
def served(tmp_path):
    servers = []

    def serve(device, path=None):
        server = BusServer(path or tmp_path / f'bus{len(servers)}.sock', device).start()
        servers.append(server)
        return server

    yield serve
    for server in servers:
        server.stop()


def test_the_driver_sets_up_and_reads_the_chip_through_the_socket(served):
    server = served(Mpu6050Emulator(samples=[SAMPLE]))
    chip = Mpu6050(SocketBus(server.path), 0x68, Mpu6050Settings(), sleep=lambda seconds: None)
    chip.setup()
    sample = chip.read_sample()
    assert sample.acceleration[2] == pytest.approx(9.80665)
    assert sample.angular_velocity.tolist() == pytest.approx([0.017453, -0.034907, 0.052360], abs=1e-5)


def test_a_nack_comes_back_as_the_kernels_oserror(served):
    bus = SocketBus(served(Mpu6050Emulator(address=0x68)).path)
    with pytest.raises(OSError) as raised:
        bus.read_byte_data(0x69, 0x75)
    assert raised.value.errno == errno.EREMOTEIO
    with pytest.raises(Mpu6050Error, match='no MPU-6050 answers'):
        Mpu6050(bus, 0x69, Mpu6050Settings(), sleep=lambda seconds: None).setup()


def test_no_server_is_an_oserror_and_a_restarted_one_is_found_again(served, tmp_path):
    path = tmp_path / 'bus.sock'
    bus = SocketBus(path)
    with pytest.raises(OSError):
        bus.read_byte_data(0x68, 0x75)  # nothing serves it yet
    first = served(Mpu6050Emulator(), path)
    assert bus.read_byte_data(0x68, 0x75) == 0x68
    first.stop()
    with pytest.raises(OSError):
        bus.read_byte_data(0x68, 0x75)  # the emulator is gone: as a pulled bus
    served(Mpu6050Emulator(who_am_i=0x72), path)
    assert bus.read_byte_data(0x68, 0x75) == 0x72  # the same bus object, reconnected


def test_a_malformed_request_is_refused_and_the_connection_serves_on(served):
    import socket

    server = served(Mpu6050Emulator())
    connection = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    connection.connect(str(server.path))
    connection.send(b'\x03\x68')  # too short
    assert connection.recv(64) == bytes([1, errno.EINVAL])
    connection.send(bytes([3, 0x68, 0x3B, 200]))  # a block longer than SMBus allows
    assert connection.recv(64) == bytes([1, errno.EINVAL])
    connection.send(bytes([1, 0x68, 0x75, 0]))
    assert connection.recv(64) == bytes([0, 0x68])
    connection.close()
