"""Scenes around a person: the synthesis config and the object sources (primitives, pybullet meshes, ShapeNet)."""
