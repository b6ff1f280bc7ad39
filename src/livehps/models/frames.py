"""Coordinate frames a model may predict in (beyond the paper; docs/model.md "Frames").

- **Sensor-relative frame** (``ModelConfig.frame = "sensor"``): each window is rotated about the
  vertical (world Z) axis by minus the azimuth of its mean point centre ``Loc`` seen from the
  sensor (at x = y = 0, as in every LiDAR's own frame), so the person always stands on the +x
  axis; the outputs are rotated back. What the network sees then depends on the person's heading
  *relative to the line of sight* only, which is what decides how the scan looks. The paper
  predicts in the world frame (``frame = "world"``).
- **Torso frame for the SMPL solver** (``ModelConfig.solver_frame = "torso"``): the solver gets
  the refined joints expressed in the frame that best aligns the body model's rest torso joints
  with them (Kabsch), and predicts the root rotation relative to that frame; the heading and
  tilt that the joints already hold reach the output by construction instead of being learned.
  The paper's solver reads the joints as they are (``solver_frame = "input"``).
"""

from __future__ import annotations

import torch

from livehps.rotations import matrix_to_rot6d

# pelvis-relative torso joints used for the torso frame: hips, spine, neck, collars (SMPL ids)
TORSO_JOINTS = (1, 2, 3, 6, 9, 12, 13, 14)


def sensor_yaw(loc: torch.Tensor) -> torch.Tensor:
    """loc (B, L, 3) world metres -> (B,) azimuth (radians) of the window's mean point centre."""
    centre = loc.mean(dim=1)
    return torch.atan2(centre[:, 1], centre[:, 0])


def yaw_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """(B,) radians -> (B, 3, 3) rotations about +Z (column vectors: x' = R @ x)."""
    cos, sin = torch.cos(yaw), torch.sin(yaw)
    zero, one = torch.zeros_like(yaw), torch.ones_like(yaw)
    rows = [torch.stack([cos, -sin, zero], -1), torch.stack([sin, cos, zero], -1), torch.stack([zero, zero, one], -1)]
    return torch.stack(rows, dim=-2)


def rotate_points(values: torch.Tensor, rotation: torch.Tensor) -> torch.Tensor:
    """values (B, ..., 3) by one (B, 3, 3) rotation per window: R @ x for every vector."""
    shape = values.shape
    flat = values.reshape(shape[0], -1, 3)
    return (flat @ rotation.transpose(1, 2).to(values.dtype)).reshape(shape)


def rotate_root(rotmat: torch.Tensor, rotation: torch.Tensor) -> torch.Tensor:
    """rotmat (B, L, 24, 3, 3) local rotations: the root's (joint 0) left-multiplied by (B, 3, 3)."""
    root = rotation.to(rotmat.dtype)[:, None] @ rotmat[:, :, 0]
    return torch.cat([root[:, :, None], rotmat[:, :, 1:]], dim=2)


def root_to_world(rot6d: torch.Tensor, rotmat: torch.Tensor,
                  rotation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """(B, L, 24, 6) and (B, L, 24, 3, 3) rotations with the root's turned by (B, 3, 3) ``rotation``
    (``rotate_root``; the 6D root taken from the turned matrix) -> (rot6d, rotmat)."""
    rotmat = rotate_root(rotmat, rotation)
    return torch.cat([matrix_to_rot6d(rotmat[:, :, :1]), rot6d[:, :, 1:]], dim=2), rotmat


def torso_frame(joints_local: torch.Tensor, rest_local: torch.Tensor) -> torch.Tensor:
    """joints_local (..., 24, 3) pelvis-relative, rest_local (24, 3) pelvis-relative rest joints ->
    (..., 3, 3) the rotation R minimising sum_k |R rest_k - joint_k|^2 over the torso joints
    (Kabsch; no gradient: the frame is a reference, the solver learns the residual)."""
    with torch.no_grad():
        ids = list(TORSO_JOINTS)
        source = rest_local[ids].to(joints_local.dtype).float()  # (K, 3)
        target = joints_local[..., ids, :].float()  # (..., K, 3)
        covariance = target.transpose(-1, -2) @ source  # (..., 3, 3) sum_k t_k s_k^T
        u, _, vh = torch.linalg.svd(covariance)
        det = torch.linalg.det(u @ vh)
        fix = torch.ones_like(covariance[..., 0])
        fix[..., 2] = torch.where(det < 0, -1.0, 1.0)
        rotation = (u * fix[..., None, :]) @ vh
    return rotation.to(joints_local.dtype)


# output keys (models' forward dicts) by how a rotation about Z acts on them
POSITION_KEYS = ("joints_tbt", "translation_tbt", "joints_kpo", "translation_kpo", "joints_refined", "smpl_joints",
                 "vertices")  # fmt: skip
VECTOR_KEYS = ("offset_tbt", "offset_kpo", "velocity", "velocity_translation")


# the outputs of ``pose_body``: posed in the world already when it was given the rotation
POSED_KEYS = ("rot6d", "rotmat", "smpl_trans", "smpl_joints", "vertices")


def outputs_to_world(out: dict[str, torch.Tensor], rotation: torch.Tensor,
                     posed_in_world: bool = False) -> dict[str, torch.Tensor]:  # fmt: skip
    """A forward dict computed in a window-rotated frame -> the world frame, given the (B, 3, 3)
    rotation from that frame to the world: positions, vectors, the root rotation and SMPL trans
    (``posed_in_world``: the ``POSED_KEYS`` are in the world already and kept)."""
    world = dict(out)
    for key in POSITION_KEYS + VECTOR_KEYS:
        if key in out and not (posed_in_world and key in POSED_KEYS):
            world[key] = rotate_points(out[key], rotation)
    if posed_in_world:
        return world
    if "rotmat" in out:
        world["rot6d"], world["rotmat"] = root_to_world(out["rot6d"], out["rotmat"], rotation)
    if "smpl_trans" in out:  # trans = T - J_pelvis(betas): the rest pelvis offset does not rotate
        pelvis_rest = out["smpl_joints"][:, :, 0] - out["smpl_trans"]
        world["smpl_trans"] = world["smpl_joints"][:, :, 0] - pelvis_rest
    return world
