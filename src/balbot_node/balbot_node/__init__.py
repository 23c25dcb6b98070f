"""The rclpy side that balbot's nodes and tools share (balbot_model stays free of rclpy)."""
