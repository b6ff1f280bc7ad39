"""Predicted mesh over the ground-truth mesh, seen from the sensor and from the side (one PNG per
sequence, a column per frame): the picture to look at before believing a results table."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from livehps.viz.mesh import draw_mesh  # noqa: E402

GT_COLOUR, PRED_COLOUR = (0.75, 0.75, 0.75), (0.35, 0.55, 0.95)


def view_frame(pelvis: np.ndarray, side: bool) -> np.ndarray:
    """(3, 3) rows = (right, up, towards the viewer) in the Z-up world: the viewer is the sensor at
    the origin (or 90 degrees to its side)."""
    forward = np.array([pelvis[0], pelvis[1], 0.0])
    forward /= np.linalg.norm(forward) + 1e-9
    up = np.array([0.0, 0.0, 1.0])
    if side:
        forward = np.cross(up, forward)
    towards = -forward
    return np.stack([np.cross(up, towards), up, towards])


def render_comparison(gt_vertices: np.ndarray, pred_vertices: np.ndarray, faces: np.ndarray, out: Path,
                      points: list[np.ndarray] | None = None, frames: list[int] | None = None,
                      title: str = "") -> Path:  # fmt: skip
    """(T, V, 3) world vertices of both bodies, (F, 3) faces -> PNG: rows sensor view / side view,
    a column per frame in ``frames`` (default 4 evenly spaced); ``points`` (per frame (N, 3)) drawn
    in the sensor view. Grey: ground truth, blue: prediction."""
    frames = frames or list(np.linspace(0, len(gt_vertices) - 1, 4).astype(int))
    figure, axes = plt.subplots(2, len(frames), figsize=(3 * len(frames), 6), dpi=90, squeeze=False)
    for column, frame in enumerate(frames):
        centre = gt_vertices[frame].mean(0)
        for row, side in enumerate((False, True)):
            rotation = view_frame(centre, side)
            ax = axes[row, column]
            both = []
            for vertices, colour in ((gt_vertices[frame], GT_COLOUR), (pred_vertices[frame], PRED_COLOUR)):
                local = (vertices - centre) @ rotation.T
                draw_mesh(ax, local, faces, "front", colour)
                both.append(local)
            if points is not None and not side and len(points[frame]):
                local = (points[frame] - centre) @ rotation.T
                ax.scatter(local[:, 0], local[:, 1], s=1.5, c="k", alpha=0.6)
                both.append(local)
            stacked = np.concatenate(both)
            ax.set_xlim(stacked[:, 0].min() - 0.1, stacked[:, 0].max() + 0.1)
            ax.set_ylim(stacked[:, 1].min() - 0.1, stacked[:, 1].max() + 0.1)
            ax.set_title(f"frame {frame}, {'side' if side else 'sensor'} view", fontsize=8)
    figure.suptitle(f"{title}  (grey: ground truth, blue: prediction, dots: input points)", fontsize=9)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    plt.close(figure)
    return out
