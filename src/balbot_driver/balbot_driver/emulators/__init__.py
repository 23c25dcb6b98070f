"""Device emulators for tests and bench runs without hardware.

:mod:`.qik_emulator` and :mod:`.encoder_board_emulator` serve a
pseudo-terminal (the driver opens its slave end, or a stable symlink to it);
:mod:`.mpu6050_emulator` is a register file that stands in for smbus2.SMBus.
"""
