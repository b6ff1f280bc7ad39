"""Datasets: real datasets as split files (``sources``), simulated IMU readings (``imu``)."""
