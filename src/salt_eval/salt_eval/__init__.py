"""SALT-ROS evaluator (pure core, no rclpy): metrics, loading, ``salt eval`` and ``salt report``."""
