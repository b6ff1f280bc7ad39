"""Optional test-time refinement (``--refine``, off by default; beyond the paper): gradient steps that fit the SMPL
pose, shape and translation of a whole captured sequence to what the network and the scan say.

It runs once on the sequence after the windows are blended (``windowing.run_windows``): every frame
is fitted once and the smoothness term spans the window seams. Objective over the T frames (metres):
- joints: squared distance of the body's joints to the network's refined (KPO) joints, which the
  solver's rotations only approximate;
- points: a robust (Geman-McClure, scale ``point_scale``) distance of every observed point to the
  nearest body vertex of a fixed subset: points far from the body (objects, other people) saturate
  and pull nothing. This term gives the gain (docs/model.md "Test-time refinement");
- smoothness: squared second difference of the joints over time;
- prior: squared change of the 6D pose and betas from the network's answer (stay near it).
Each term is a mean per frame, summed over the frames (a frame weighs the same in a short and a long
sequence). Adam, ``iterations`` steps, the network untouched; gradients only flow into the fitted
values. Its ``eps`` is large on purpose: a value whose gradient is far below it takes a plain
gradient step (continuous in the input) instead of Adam's step of about lr whatever the size, whose
sign flips where the gradient is near zero; and the points are matched to their nearest vertices
once, at the network's answer. With both, an input changed by rounding changes the answer only
about the frames where the network's own answer changed (docs/model.md "Test-time refinement").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from livehps.body import BodyModel
from livehps.rotations import matrix_to_rot6d, rot6d_to_matrix

# capture and eval without --refine / --no-refine: off. The refinement is more accurate on average
# (docs/model.md "Test-time refinement"), but offline capture runs at a third of its speed with it,
# and where the network's own answer changes with rounding (other points sampled) it grows the change.
REFINE_BY_DEFAULT = False


@dataclass
class Refinement:
    """Chosen on noisemotion/val and val64 (docs/model.md "Test-time refinement"): 32 Adam steps;
    the prior's weight 3.0 (part 23: keeps the twists that neither the joints nor the points hold
    where the network put them); since 2026-12-25 (sixth session) ``eps`` 0.1, lr 0.02 and the
    points matched once. Adam's own 1e-8, lr 0.01 and a search every 4th step changed the answer by
    up to 4.7 cm, in up to 47 frames of a 320-frame sequence, when the points were rounded by 5 um;
    now the frames it changes are those where the network's own answer changed (and two beside
    them). The cost: 2.1-2.2 mm of J Err (PS) on validation."""

    iterations: int = 32
    lr: float = 0.02  # Adam's largest step: ~0.02 per step on each 6D entry and metre of the pelvis
    joints: float = 1.0
    points: float = 0.3
    point_scale: float = 0.05  # m: the robust kernel's scale
    smooth: float = 1.0
    prior: float = 3.0  # 0.1 until 2026-12-25
    vertex_stride: int = 8  # the point term's vertex subset
    match_every: int = 0  # steps between the points' nearest-vertex searches (ICP-style); 0: once, at the start
    eps: float = 0.1  # Adam's eps on the frame-summed objective (1e-8: Adam's own; the earlier default)


def nearest_vertices(points: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """points (F, P, 3), vertices (F, V, 3) -> (F, P) index of each point's nearest vertex (no gradient;
    in chunks of frames: a whole sequence's (F, P, V) distances would not fit)."""
    with torch.no_grad():
        # about each frame's first point: cdist's |x|^2 + |y|^2 - 2xy in float32 loses millimetres at
        # 20 m from the sensor (1.3 % of the matches were not the nearest, docs/model.md)
        origin = points[:, :1]
        points, vertices = points - origin, vertices - origin
        return torch.cat([torch.cdist(points[k : k + 64], vertices[k : k + 64]).argmin(-1)
                          for k in range(0, len(points), 64)])  # fmt: skip


def nearest_squared(points: torch.Tensor, vertices: torch.Tensor, nearest: torch.Tensor | None = None) -> torch.Tensor:
    """points (F, P, 3), vertices (F, V, 3) -> (F, P) squared distance of each point to its nearest
    vertex (``nearest``: the indices, found by ``nearest_vertices`` when not given). The distance is
    differentiated at the nearest vertex: the gradient of the minimum wherever it is unique, without
    cdist's dense (F, P, V) backward (6x faster per step here)."""
    nearest = nearest_vertices(points, vertices) if nearest is None else nearest
    matched = torch.gather(vertices, 1, nearest[..., None].expand(-1, -1, 3))
    return (points - matched).square().sum(-1)


def distinct_points(points: torch.Tensor) -> torch.Tensor:
    """points (F, P, 3) -> (F, P) bool, True at each distinct point's first occurrence: frames with
    fewer points than P are tiled (``preprocess``), and each observed point should count once, however
    the frame was tiled."""
    mask = torch.zeros(points.shape[:2], dtype=torch.bool)
    for frame in range(len(points)):
        _, inverse = torch.unique(points[frame], dim=0, return_inverse=True)
        first = torch.full((int(inverse.max()) + 1,), points.shape[1], dtype=torch.long)
        first.scatter_reduce_(0, inverse, torch.arange(points.shape[1]), reduce="amin")
        mask[frame, first] = True
    return mask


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
    distinct = distinct_points(points[observed]).to(dtype)
    vertex_ids = torch.arange(0, body.n_vertices, config.vertex_stride)
    optimiser = torch.optim.Adam([pose, shape, pelvis], lr=config.lr, eps=config.eps)
    nearest = None
    with torch.enable_grad():
        for step in range(config.iterations):
            frame_betas = shape[:, None].expand(-1, length, -1).reshape(frames, -1)
            rest_pelvis = body.rest_joints(frame_betas)[:, 0]
            posed = body(rot6d_to_matrix(pose).reshape(frames, 24, 3, 3), frame_betas,
                         pelvis.reshape(frames, 3) - rest_pelvis, vertex_ids)  # fmt: skip
            joints = posed.joints.view(batch, length, 24, 3)
            loss = config.joints * (joints - target).square().sum(-1).mean()
            if config.points and observed.any():
                if nearest is None or (config.match_every and step % config.match_every == 0):
                    nearest = nearest_vertices(points[observed], posed.vertices[observed])
                squared = nearest_squared(points[observed], posed.vertices[observed], nearest)
                robust = squared / (squared + config.point_scale**2)
                loss = loss + config.points * (robust * distinct).sum() / distinct.sum()
            if config.smooth and length > 2:
                accel = joints[:, 2:] - 2 * joints[:, 1:-1] + joints[:, :-2]
                loss = loss + config.smooth * accel.square().sum(-1).mean()
            if config.prior:
                change = (pose - start_pose).square().mean() + (shape - start_betas).square().mean()
                loss = loss + config.prior * change
            optimiser.zero_grad(set_to_none=True)
            (loss * frames).backward()  # the terms' means per frame, summed over the frames
            optimiser.step()
    return pose.detach().float(), shape.detach().float(), pelvis.detach().float()


def refine_sequence(body: BodyModel, rotmat: np.ndarray, pelvis: np.ndarray, betas: np.ndarray,
                    target_joints: np.ndarray, points_world: np.ndarray,
                    config: Refinement | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """A blended sequence: rotmat (T, 24, 3, 3), pelvis (T, 3), betas (S,), target joints (T, 24, 3),
    points_world (T, P, 3) -> refined (rotmat, pelvis, betas), float64, as one window of T frames."""
    rot6d, refined_betas, refined_pelvis = refine_window(
        body, matrix_to_rot6d(torch.as_tensor(rotmat, dtype=torch.float32))[None],
        torch.as_tensor(betas, dtype=torch.float32)[None], torch.as_tensor(pelvis, dtype=torch.float32)[None],
        torch.as_tensor(target_joints, dtype=torch.float32)[None],
        torch.as_tensor(points_world, dtype=torch.float32)[None], config,
    )  # fmt: skip
    return (rot6d_to_matrix(rot6d[0]).double().numpy(), refined_pelvis[0].double().numpy(),
            refined_betas[0].double().numpy())  # fmt: skip
