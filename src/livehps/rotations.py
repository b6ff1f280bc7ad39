"""Rotation conversions used across the project (thin, tested wrappers over roma).

Conventions, fixed once for the whole code base:

- axis-angle: (..., 3) rotation vectors, radians.
- matrix: (..., 3, 3), acting on column vectors (``x_world = R @ x_local``).
- 6D (Zhou et al. 2019): the first two *columns* of the matrix, stored row-major as
  ``R[..., :, :2].reshape(..., 6)``, i.e. ``[r00, r01, r10, r11, r20, r21]`` (the layout of
  the SPIN / LiveHPS code). Decoding is Gram-Schmidt.
- quaternion: (..., 4) in **wxyz** order (scalar first, as DeepMimic and most mocap formats);
  roma itself is xyzw, the conversion happens here only.
"""

from __future__ import annotations

import roma
import torch


def axis_angle_to_matrix(axis_angle: torch.Tensor) -> torch.Tensor:
    """(..., 3) radians -> (..., 3, 3)."""
    return roma.rotvec_to_rotmat(axis_angle)


def matrix_to_axis_angle(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) radians, angle in [0, pi]."""
    return roma.rotmat_to_rotvec(matrix)


def rot6d_to_matrix(rot6d: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt on the two stored columns."""
    return roma.special_gramschmidt(rot6d.reshape(*rot6d.shape[:-1], 3, 2))


def matrix_to_rot6d(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): the first two columns, row-major."""
    return matrix[..., :, :2].reshape(*matrix.shape[:-2], 6)


def quaternion_to_matrix(quat_wxyz: torch.Tensor) -> torch.Tensor:
    """(..., 4) wxyz (normalised here) -> (..., 3, 3)."""
    quat_xyzw = torch.cat([quat_wxyz[..., 1:], quat_wxyz[..., :1]], dim=-1)
    return roma.unitquat_to_rotmat(quat_xyzw / quat_xyzw.norm(dim=-1, keepdim=True))


def matrix_to_quaternion(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 4) wxyz with w >= 0."""
    quat_xyzw = roma.rotmat_to_unitquat(matrix)
    quat_wxyz = torch.cat([quat_xyzw[..., 3:], quat_xyzw[..., :3]], dim=-1)
    return torch.where(quat_wxyz[..., :1] < 0, -quat_wxyz, quat_wxyz)


def geodesic_angle(matrix_a: torch.Tensor, matrix_b: torch.Tensor) -> torch.Tensor:
    """Angle of ``A^T B`` in radians, (...,), in [0, pi]; stable near 0 and pi."""
    return roma.rotmat_geodesic_distance(matrix_a, matrix_b)


def to_matrix(rotations: torch.Tensor, n_joints: int) -> torch.Tensor:
    """Any supported per-joint layout -> (B, n_joints, 3, 3).

    Accepted: (B, J, 3) or (B, 3J) axis-angle, (B, J, 6) or (B, 6J) 6D, (B, J, 3, 3) matrices.
    Raises ValueError naming the expected shapes otherwise.
    """
    shape = tuple(rotations.shape)
    batch = shape[0] if rotations.dim() >= 2 else None
    if rotations.dim() == 4 and shape[1:] == (n_joints, 3, 3):
        return rotations
    if rotations.dim() == 3 and shape[1:] == (n_joints, 3):
        return axis_angle_to_matrix(rotations)
    if rotations.dim() == 3 and shape[1:] == (n_joints, 6):
        return rot6d_to_matrix(rotations)
    if rotations.dim() == 2 and shape[1] == 3 * n_joints:
        return axis_angle_to_matrix(rotations.reshape(batch, n_joints, 3))
    if rotations.dim() == 2 and shape[1] == 6 * n_joints:
        return rot6d_to_matrix(rotations.reshape(batch, n_joints, 6))
    raise ValueError(
        f"pose has shape {shape}; expected (B, {n_joints}, 3) or (B, {3 * n_joints}) axis-angle, "
        f"(B, {n_joints}, 6) or (B, {6 * n_joints}) 6D, or (B, {n_joints}, 3, 3) matrices"
    )
