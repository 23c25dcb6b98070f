"""Hardware drivers: MPU-6050 IMU over I2C (smbus2), wheel encoders and the Pololu Qik 2s9v1 over serial (pyserial)."""
