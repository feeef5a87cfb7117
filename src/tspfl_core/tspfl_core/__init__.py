"""The ROS-free core of tspfl (no rclpy): model, dynamics, task spaces, PFL, tracking, goals, balancing."""
