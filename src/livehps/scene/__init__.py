"""Scenes around a person: object sources (primitives, pybullet meshes, ShapeNet) and composition."""
