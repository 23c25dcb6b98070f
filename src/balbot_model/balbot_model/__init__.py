"""balbot_model: parameters, equations of motion, linearization, motor model.

Plain Python (numpy, scipy, python-control); never imports rclpy.
"""
