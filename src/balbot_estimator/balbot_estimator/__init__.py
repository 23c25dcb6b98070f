"""Two-state Kalman tilt and gyro-bias estimator (filterpy) forming the full balance state."""
