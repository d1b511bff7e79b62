"""Odometry, keyframes and superframes."""
