"""``livehps demo``: pose the default body and write a mesh and a picture of it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import trimesh

from livehps.body import JOINT_NAMES, BodyModel
from livehps.viz.mesh import render_mesh_png


def demo_pose() -> torch.Tensor:
    """(1, 24, 3) axis-angle: a relaxed stride with lowered arms (radians)."""
    pose = torch.zeros(1, 24, 3)
    angles = {
        "left_shoulder": (0.0, 0.0, -1.2), "right_shoulder": (0.0, 0.0, 1.2),
        "left_elbow": (0.0, -0.6, 0.0), "right_elbow": (0.0, 0.6, 0.0),
        "left_hip": (-0.45, 0.0, 0.05), "right_hip": (0.35, 0.0, -0.05),
        "left_knee": (0.25, 0.0, 0.0), "right_knee": (0.7, 0.0, 0.0),
        "spine2": (0.1, 0.0, 0.0), "head": (-0.1, 0.15, 0.0),
    }  # fmt: skip
    for name, axis_angle in angles.items():
        pose[0, JOINT_NAMES.index(name)] = torch.tensor(axis_angle)
    return pose


def run_demo(out: Path, body: BodyModel | None = None) -> list[Path]:
    """Write ``posed_body.ply`` and ``posed_body.png`` under ``out``; returns the paths."""
    body = body or BodyModel()
    out.mkdir(parents=True, exist_ok=True)
    with torch.no_grad():
        result = body(demo_pose(), betas=torch.tensor([[1.0, -0.5]]))
    vertices = result.vertices[0].numpy()
    faces = body.faces.numpy()
    mesh_path = out / "posed_body.ply"
    trimesh.Trimesh(vertices, faces, process=False).export(mesh_path)
    height = float(np.ptp(vertices[:, 1]))
    png = render_mesh_png(vertices, faces, out / "posed_body.png", f"default body, betas=[1, -0.5], {height:.2f} m")
    return [mesh_path, png]
