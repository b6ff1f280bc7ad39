"""Object meshes for scene noise: trimesh primitives, pybullet_data meshes, its random convex
objects, and a ShapeNet directory loader. Every mesh comes back Z up, metres, resting on z = 0,
centred on the z axis, at a plausible real-world size.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

# pybullet_data meshes: relative path -> range of the largest dimension (m) we give it
PYBULLET_MESHES = {
    "table/table.obj": (1.0, 1.6), "table_square/table.obj": (0.8, 1.2), "teddy2_VHACD_CHs.obj": (0.5, 1.0),
    "duck.obj": (0.4, 0.8), "bunny.obj": (0.4, 0.8), "soccerball.obj": (0.22, 0.24), "objects/mug.obj": (0.3, 0.6),
    "tray/tray_textured.obj": (0.5, 0.8), "toys/concave_box.obj": (0.4, 0.9), "toys/cylinder.obj": (0.4, 1.0),
    "toys/prism.obj": (0.4, 1.0), "toys/shape_sorter.obj": (0.4, 0.8), "jenga/jenga.obj": (0.3, 0.7),
    "lego/lego.obj": (0.3, 0.6), "torus/torus_textured.obj": (0.4, 0.8), "stone.obj": (0.3, 0.8),
}  # fmt: skip


@dataclass
class ObjectMesh:
    """A rigid object: vertices (V, 3) in its own frame (Z up, base on z = 0), faces (F, 3)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray

    @property
    def radius(self) -> float:
        """Horizontal radius (m) of the footprint about the z axis."""
        return float(np.linalg.norm(self.vertices[:, :2], axis=1).max())

    def placed(self, position: np.ndarray, yaw: float) -> np.ndarray:
        """World vertices (V, 3) after a rotation about z and a translation to ``position`` (3,)."""
        c, s = np.cos(yaw), np.sin(yaw)
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return self.vertices @ rotation.T + position


def normalise(mesh: trimesh.Trimesh, size: float, name: str, y_up: bool = False) -> ObjectMesh:
    """Scale so the largest extent is ``size`` m, centre on z, rest on z = 0 (Y-up files turned Z-up)."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if y_up:
        vertices = vertices[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
    vertices = vertices - (vertices.max(0) + vertices.min(0)) / 2
    vertices *= size / max(np.ptp(vertices, axis=0).max(), 1e-9)
    vertices[:, 2] -= vertices[:, 2].min()
    return ObjectMesh(name, vertices, np.asarray(mesh.faces, dtype=np.int64))


def primitive(kind: str, rng: np.random.Generator) -> ObjectMesh:
    """box, pole, capsule, ball, wall, chair (a seat on four legs), cart (a box on a frame)."""
    if kind == "box":
        mesh = trimesh.creation.box(rng.uniform([0.3, 0.3, 0.3], [1.0, 1.0, 1.2]))
    elif kind == "pole":
        mesh = trimesh.creation.cylinder(radius=rng.uniform(0.04, 0.15), height=rng.uniform(1.5, 3.5), sections=16)
    elif kind == "capsule":
        mesh = trimesh.creation.capsule(height=rng.uniform(0.3, 1.0), radius=rng.uniform(0.1, 0.3), count=[8, 8])
    elif kind == "ball":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=rng.uniform(0.11, 0.2))
    elif kind == "wall":
        mesh = trimesh.creation.box([rng.uniform(1.0, 3.0), rng.uniform(0.1, 0.25), rng.uniform(1.0, 2.5)])
    elif kind == "chair":
        seat = trimesh.creation.box([0.45, 0.45, 0.05])
        seat.apply_translation([0, 0, 0.45])
        back = trimesh.creation.box([0.45, 0.05, 0.45])
        back.apply_translation([0, 0.2, 0.7])
        legs = [trimesh.creation.box([0.04, 0.04, 0.45]) for _ in range(4)]
        for leg, (x, y) in zip(legs, [(-0.2, -0.2), (0.2, -0.2), (-0.2, 0.2), (0.2, 0.2)], strict=True):
            leg.apply_translation([x, y, 0.225])
        mesh = trimesh.util.concatenate([seat, back, *legs])
    elif kind == "cart":
        body = trimesh.creation.box([0.9, 0.6, 0.5])
        body.apply_translation([0, 0, 0.6])
        handle = trimesh.creation.box([0.05, 0.6, 0.5])
        handle.apply_translation([-0.45, 0, 1.0])
        mesh = trimesh.util.concatenate([body, handle])
    else:
        raise ValueError(f"unknown primitive {kind!r}")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    vertices[:, :2] -= (vertices[:, :2].max(0) + vertices[:, :2].min(0)) / 2
    vertices[:, 2] -= vertices[:, 2].min()
    return ObjectMesh(kind, vertices, np.asarray(mesh.faces, dtype=np.int64))


PRIMITIVES = ("box", "pole", "capsule", "ball", "wall", "chair", "cart")


@functools.lru_cache(maxsize=256)
def _load_mesh(path: str) -> trimesh.Trimesh:
    loaded = trimesh.load(path, force="mesh", process=False)
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"{path}: no triangles")
    return loaded


def pybullet_root() -> Path | None:
    try:
        import pybullet_data
    except ImportError:
        return None
    return Path(pybullet_data.getDataPath())


def pybullet_mesh(rng: np.random.Generator) -> ObjectMesh | None:
    """A random mesh of PYBULLET_MESHES at a random size in its range; None without pybullet."""
    root = pybullet_root()
    if root is None:
        return None
    names = sorted(PYBULLET_MESHES)
    name = names[rng.integers(len(names))]
    low, high = PYBULLET_MESHES[name]
    return normalise(_load_mesh(str(root / name)), rng.uniform(low, high), f"pybullet:{name}")


def random_urdf_mesh(rng: np.random.Generator) -> ObjectMesh | None:
    """One of pybullet's 1,000 procedurally generated convex objects, 0.3 - 1.2 m."""
    root = pybullet_root()
    if root is None:
        return None
    index = int(rng.integers(1000))
    path = root / "random_urdfs" / f"{index:03d}" / f"{index:03d}.obj"
    return normalise(_load_mesh(str(path)), rng.uniform(0.3, 1.2), f"random_urdf:{index:03d}")


def shapenet_models(root: str | os.PathLike) -> list[Path]:
    """OBJ files of a ShapeNet copy: ``<synset>/<model>/models/model_normalized.obj`` (v2) or
    ``<synset>/<model>/model.obj`` (v1)."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"{root}: ShapeNet directory not found")
    models = sorted(root.glob("*/*/models/model_normalized.obj")) + sorted(root.glob("*/*/model.obj"))
    if not models:
        raise ValueError(f"{root}: no ShapeNet models (expected <synset>/<model>/models/model_normalized.obj)")
    return models


def shapenet_mesh(models: list[Path], rng: np.random.Generator) -> ObjectMesh:
    """A random ShapeNet model (Y up in the files), 0.4 - 1.6 m."""
    path = models[int(rng.integers(len(models)))]
    return normalise(_load_mesh(str(path)), rng.uniform(0.4, 1.6), f"shapenet:{path.parent.name}", y_up=True)


def sample_object(
    sources: dict[str, float], rng: np.random.Generator, shapenet: list[Path] | None = None
) -> ObjectMesh:
    """An object from a source drawn with the given weights (primitive, pybullet, random_urdf, shapenet)."""
    names = [name for name, weight in sources.items() if weight > 0]
    weights = np.array([sources[name] for name in names], dtype=np.float64)
    source = names[rng.choice(len(names), p=weights / weights.sum())]
    mesh = None
    if source == "pybullet":
        mesh = pybullet_mesh(rng)
    elif source == "random_urdf":
        mesh = random_urdf_mesh(rng)
    elif source == "shapenet":
        if not shapenet:
            raise ValueError("object source 'shapenet' needs scene.shapenet_dir")
        mesh = shapenet_mesh(shapenet, rng)
    elif source != "primitive":
        raise ValueError(f"unknown object source {source!r}")
    return mesh or primitive(PRIMITIVES[int(rng.integers(len(PRIMITIVES)))], rng)
