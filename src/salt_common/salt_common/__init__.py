"""Shared core of SALT-ROS. Modules here import no rclpy unless their name says ``ros``."""
