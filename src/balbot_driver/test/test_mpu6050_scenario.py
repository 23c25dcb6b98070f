"""The MPU-6050 emulator's scenario file, which imu_node's ``emulator_scenario`` parameter names."""

import pytest

from balbot_driver.emulators.mpu6050_emulator import Mpu6050Emulator
from balbot_model.file_limits import FileRefusedError


def test_a_scenario_file_gives_the_constructor_arguments(tmp_path):
    path = tmp_path / 'scenario.yaml'
    path.write_text('address: 0x69\nfail_reads: [3]\n')
    emulator = Mpu6050Emulator.from_scenario(path)
    assert emulator.address == 0x69 and emulator.fail_reads == {3}


def test_a_scenario_that_is_not_a_small_regular_file_is_refused_unread(tmp_path):
    with pytest.raises(FileRefusedError, match='^emulator scenario /dev/zero is a character device'):
        Mpu6050Emulator.from_scenario('/dev/zero')
    big = tmp_path / 'big.yaml'
    big.write_bytes(b'#' * ((1 << 20) + 1))
    with pytest.raises(FileRefusedError, match='over the 1 MiB limit'):
        Mpu6050Emulator.from_scenario(big)
