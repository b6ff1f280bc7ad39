"""Simulated LiDAR: sensor models (YAML), ray patterns and labelled ray casting with Open3D."""
