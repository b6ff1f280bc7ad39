"""Optional test-time refinement (``--refine``; beyond the paper): a few gradient steps per window
that fit the SMPL pose, shape and translation to what the network and the scan say.

Objective per window (B windows of L frames, metres):
- joints: squared distance of the body's joints to the network's refined (KPO) joints, which the
  solver's rotations only approximate;
- points: a robust (Geman-McClure, scale ``point_scale``) distance of every observed point to the
  nearest body vertex of a fixed subset: points far from the body (objects, other people) saturate
  and pull nothing;
- smoothness: squared second difference of the joints over time;
- prior: squared change of the 6D pose and betas from the network's answer (stay near it).
Adam, ``iterations`` steps, the network untouched; gradients only flow into the fitted values.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from livehps.body import BodyModel
from livehps.rotations import rot6d_to_matrix


@dataclass
class Refinement:
    iterations: int = 8
    lr: float = 0.05
    joints: float = 1.0
    points: float = 0.3
    point_scale: float = 0.05  # m: the robust kernel's scale
    smooth: float = 1.0
    prior: float = 0.1
    vertex_stride: int = 8  # the point term's vertex subset


def refine_window(body: BodyModel, rot6d: torch.Tensor, betas: torch.Tensor, translation: torch.Tensor,
                  target_joints: torch.Tensor, points_world: torch.Tensor,
                  config: Refinement | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:  # fmt: skip
    """rot6d (B, L, 24, 6), betas (B, S), translation (B, L, 3) pelvis, target_joints (B, L, 24, 3),
    points_world (B, L, P, 3) -> refined (rot6d, betas, translation), detached, float32."""
    config = config or Refinement()
    batch, length = rot6d.shape[:2]
    frames = batch * length
    dtype = body.v_template.dtype
    start_pose, start_betas = rot6d.detach().to(dtype), betas.detach().to(dtype)
    pose = start_pose.clone().requires_grad_(True)
    shape = start_betas.clone().requires_grad_(True)
    pelvis = translation.detach().to(dtype).clone().requires_grad_(True)
    target = target_joints.detach().to(dtype)
    points = points_world.detach().to(dtype).reshape(frames, -1, 3)
    # frames without a point carry zeros (all at Loc after un-centring): nothing to fit there
    observed = (points - points[:, :1]).abs().amax(dim=(1, 2)) > 0
    vertex_ids = torch.arange(0, body.n_vertices, config.vertex_stride)
    optimiser = torch.optim.Adam([pose, shape, pelvis], lr=config.lr)
    with torch.enable_grad():
        for _ in range(config.iterations):
            frame_betas = shape[:, None].expand(-1, length, -1).reshape(frames, -1)
            rest_pelvis = body.rest_joints(frame_betas)[:, 0]
            posed = body(rot6d_to_matrix(pose).reshape(frames, 24, 3, 3), frame_betas,
                         pelvis.reshape(frames, 3) - rest_pelvis, vertex_ids)  # fmt: skip
            joints = posed.joints.view(batch, length, 24, 3)
            loss = config.joints * (joints - target).square().sum(-1).mean()
            if config.points:
                nearest = torch.cdist(points[observed], posed.vertices[observed]).amin(-1).square()
                scale = config.point_scale**2
                if nearest.numel():
                    loss = loss + config.points * (nearest / (nearest + scale)).mean()
            if config.smooth and length > 2:
                accel = joints[:, 2:] - 2 * joints[:, 1:-1] + joints[:, :-2]
                loss = loss + config.smooth * accel.square().sum(-1).mean()
            if config.prior:
                change = (pose - start_pose).square().mean() + (shape - start_betas).square().mean()
                loss = loss + config.prior * change
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
    return pose.detach().float(), shape.detach().float(), pelvis.detach().float()
