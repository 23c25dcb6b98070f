"""The MPU-6050's digital low-pass filter: its delay by DLPF_CFG (register map RM-MPU-6000A, CONFIG); plain data.

One table for the two places that need it: the emulated chip lags its samples by it
(:mod:`balbot_sim.imu_chip`), and identification models the lag it puts on the measured pitch rate
(:mod:`balbot_analysis.identification`).
"""

__all__ = ['ACCEL_DELAYS', 'GYRO_DELAYS']

#: DLPF_CFG 0-6 -> the accelerometer's delay [s]
ACCEL_DELAYS = (0.0, 2.0e-3, 3.0e-3, 4.9e-3, 8.5e-3, 13.8e-3, 19.0e-3)
#: DLPF_CFG 0-6 -> the gyro's delay [s]
GYRO_DELAYS = (0.98e-3, 1.9e-3, 2.8e-3, 4.8e-3, 8.3e-3, 13.4e-3, 18.6e-3)
