"""Shaded mesh pictures with matplotlib only (no GPU, no display): painter's algorithm in 2D."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

# view name -> (right axis, up axis, towards-viewer axis) in the body model frame (Y up, face +Z)
VIEWS = {"front": (0, 1, 2), "side": (2, 1, 0)}


def draw_mesh(ax, vertices: np.ndarray, faces: np.ndarray, view: str = "front", color=(0.62, 0.72, 0.86)) -> None:
    """Draw (V, 3) metres / (F, 3) faces onto a 2D axes, Lambert-shaded, far faces first."""
    right, up, depth = VIEWS[view]
    flip = -1.0 if view == "side" else 1.0  # keep a right-handed screen for the side view
    points = np.stack([flip * vertices[:, right], vertices[:, up]], axis=1)
    triangles = vertices[faces]
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
    light = np.zeros(3)
    light[depth], light[up], light[right] = 0.8, 0.5, 0.3 * flip
    light /= np.linalg.norm(light)
    shade = 0.25 + 0.75 * np.abs(normals @ light)
    order = np.argsort(triangles[:, :, depth].mean(1))
    colors = np.clip(np.asarray(color)[None] * shade[order, None], 0, 1)
    ax.add_collection(PolyCollection(points[faces[order]], facecolors=colors, edgecolors="none"))
    ax.set_xlim(points[:, 0].min() - 0.05, points[:, 0].max() + 0.05)
    ax.set_ylim(points[:, 1].min() - 0.05, points[:, 1].max() + 0.05)
    ax.set_aspect("equal")
    ax.axis("off")
