"""Datasets: the paper's preprocessing, synthesis runs and their HDF5 storage, windowed reads."""
