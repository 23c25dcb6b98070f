"""Simulated twin: integrates the nonlinear equations of motion and publishes the same sensor topics as the robot."""
