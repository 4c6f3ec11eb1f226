"""Offline training and evaluation (no ROS needed)."""
