"""rosbag2 recording, paper-style analysis and plots, and sensor calibration for balbot."""
