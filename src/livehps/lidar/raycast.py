"""Labelled ray casting with Open3D's RaycastingScene (every point knows what it hit)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# label of each point: what the ray hit
GROUND, HUMAN, STATIC, DYNAMIC, PERSON = 0, 1, 2, 3, 4
LABEL_NAMES = {GROUND: "ground", HUMAN: "human", STATIC: "static object", DYNAMIC: "dynamic object",
               PERSON: "other person"}  # fmt: skip


@dataclass
class MeshInstance:
    """A triangle mesh in the world frame: vertices (V, 3) m, faces (F, 3); label and instance id."""

    vertices: np.ndarray
    faces: np.ndarray
    label: int
    instance: int


@dataclass
class Scan:
    """Returns of one frame: noisy points (N, 3), noise-free hits (N, 3), labels, instance ids, ranges m,
    and the index of each return's ray in the cast ``directions``."""

    points: np.ndarray
    clean_points: np.ndarray
    labels: np.ndarray
    instances: np.ndarray
    ranges: np.ndarray
    ray_index: np.ndarray | None = None


def cast_rays(meshes: list[MeshInstance], origin: np.ndarray, directions: np.ndarray, max_range: float,
              range_noise: float = 0.0, dropout: float = 0.0, rng: np.random.Generator | None = None,
              threads: int = 1) -> Scan:  # fmt: skip
    """Cast unit ``directions`` (N, 3) from ``origin`` (3,) or per-ray origins (N, 3) against
    ``meshes``; first hits only.

    Range noise is Gaussian along the ray; ``dropout`` removes returns at random. One thread by
    default: synthesis parallelises over sequences with worker processes instead.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    labels, instances = [], []
    for mesh in meshes:
        scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(mesh.faces, dtype=np.uint32)),
        )
        labels.append(mesh.label)
        instances.append(mesh.instance)
    rays = np.empty((len(directions), 6), dtype=np.float32)
    rays[:, :3] = origin
    rays[:, 3:] = directions
    result = scene.cast_rays(o3d.core.Tensor(rays), nthreads=threads)
    distance = result["t_hit"].numpy()
    geometry = result["geometry_ids"].numpy()
    hit = np.isfinite(distance) & (distance <= max_range)
    if dropout > 0 and rng is not None:
        hit &= rng.random(len(hit)) >= dropout
    distance, geometry, directions = distance[hit].astype(np.float64), geometry[hit], directions[hit]
    origin = np.broadcast_to(origin, rays[:, :3].shape)[hit]
    clean = origin + directions * distance[:, None]
    noisy_distance = distance + (
        rng.normal(0.0, range_noise, len(distance)) if range_noise > 0 and rng is not None else 0.0
    )
    points = origin + directions * noisy_distance[:, None]
    label_of = np.asarray(labels, dtype=np.int8)
    instance_of = np.asarray(instances, dtype=np.int32)
    return Scan(points, clean, label_of[geometry], instance_of[geometry], noisy_distance, np.flatnonzero(hit))


def front_facing(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(T, F) bool: which faces of (T, V, 3) closed meshes face ``origin`` (outward normals).

    A ray's first hit on a closed surface is always a front face, so the others can be left out
    of the scene: the bounding-volume build, most of the casting time, halves.
    """
    import torch

    with torch.no_grad():
        points = torch.as_tensor(vertices, dtype=torch.float32)
        index = torch.as_tensor(faces, dtype=torch.long)
        first = points.index_select(1, index[:, 0])
        normals = torch.linalg.cross(
            points.index_select(1, index[:, 1]) - first, points.index_select(1, index[:, 2]) - first
        )
        return torch.einsum("tfc,tfc->tf", normals, first - torch.as_tensor(origin, dtype=torch.float32)).numpy() < 0


def ground_quad(centre: np.ndarray, half_size: float = 40.0, height: float = 0.0) -> MeshInstance:
    """A square ground plane (two triangles) at z = ``height`` around ``centre`` (x, y)."""
    x, y = float(centre[0]), float(centre[1])
    vertices = np.array([[x - half_size, y - half_size, height], [x + half_size, y - half_size, height],
                         [x + half_size, y + half_size, height], [x - half_size, y + half_size, height]])  # fmt: skip
    return MeshInstance(vertices, np.array([[0, 1, 2], [0, 2, 3]]), GROUND, -1)


def in_azimuth_window(low: np.ndarray, high: np.ndarray, origin: np.ndarray, window: tuple[float, float]) -> bool:
    """Whether a horizontal box (low, high: (2,) x-y corners), as a circle seen from ``origin``,
    overlaps the azimuth window (low, high) radians."""
    centre = (low + high) / 2 - origin[:2]
    radius = float(np.linalg.norm(high - low)) / 2
    distance = float(np.linalg.norm(centre))
    if distance <= radius:
        return True
    half = np.arcsin(radius / distance)
    middle = (window[0] + window[1]) / 2
    half_window = np.mod(window[1] - window[0], 2 * np.pi) / 2
    offset = abs(np.angle(np.exp(1j * (np.arctan2(centre[1], centre[0]) - middle))))
    return offset <= half + half_window
