"""SMPL-format linear blend skinning in PyTorch: one small forward call, as smplx.

    body = BodyModel()                       # embedded open model, or BodyModel.from_file(path)
    out = body(pose, betas, transl)          # pose (B, 24, 3) axis-angle, (B, 24, 6) or (B, 24, 3, 3)
    out.vertices, out.joints, out.joint_rotations

Frames: the model's canonical frame is SMPL's (Y up, the body faces +Z, its left is +X),
metres. A world frame with Z up (AMASS) is reached through the global orientation.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from livehps.body.io import BodyModelData, load_body_model_data
from livehps.rotations import to_matrix


@dataclass
class BodyOutput:
    """Result of a forward pass (all in metres, world frame = model frame + transl).

    vertices (B, V, 3); joints (B, J, 3); joint_rotations (B, J, 3, 3) global rotation of each
    joint's frame relative to the rest pose; rest_joints (B, J, 3) shaped, unposed, untranslated.
    """

    vertices: torch.Tensor
    joints: torch.Tensor
    joint_rotations: torch.Tensor
    rest_joints: torch.Tensor


def _blend(weights: torch.Tensor, transforms: torch.Tensor, vertices: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """(blended (V, 3, 4, B) per-vertex transforms, rest (V, 3, B) vertices, skinned (B, V, 3)):
    one (V, J) x (J, 12 B) GEMM blends the whole batch's transforms, then each is applied to
    (x, y, z, 1) elementwise. The frames are the innermost axis throughout: elementwise products
    over (3, 4) blocks or (3, 1) x (1, 4) batched matrix products ran 2-4x slower on CPU (forward
    + backward at 512 frames x 862 vertices: 25 vs 45 ms, docs/model.md)."""
    batch, n_joints = transforms.shape[:2]
    blended = (weights @ transforms.permute(1, 2, 3, 0).reshape(n_joints, 12 * batch)).view(-1, 3, 4, batch)
    rest = vertices.permute(1, 2, 0).contiguous()  # (V, 3, B)
    skinned = blended[:, :, 3].clone()
    for axis in range(3):
        skinned.addcmul_(blended[:, :, axis], rest[:, None, axis])
    return blended, rest, skinned.permute(2, 0, 1).contiguous()


class _BlendSkinning(torch.autograd.Function):
    """``_blend``'s skinned vertices with the backward in the same frames-innermost layout (autograd
    over the strided views was slower); the same numbers as autograd (tested)."""

    @staticmethod
    def forward(ctx, weights, transforms, vertices):  # noqa: ANN001, ANN205
        blended, rest, skinned = _blend(weights, transforms, vertices)
        ctx.save_for_backward(weights, blended, rest)
        return skinned

    @staticmethod
    def backward(ctx, grad_skinned):  # noqa: ANN001, ANN205
        weights, blended, rest = ctx.saved_tensors
        n_vertices, n_joints, batch = weights.shape[0], weights.shape[1], rest.shape[2]
        grad = grad_skinned.permute(1, 2, 0).contiguous()  # (V, 3, B)
        grad_transforms = grad_vertices = None
        if ctx.needs_input_grad[1]:  # the outer products grad x (x, y, z, 1), blended back to the joints
            outer = grad.new_empty(n_vertices, 3, 4, batch)
            outer[:, :, 3] = grad
            torch.mul(grad[:, :, None], rest[:, None], out=outer[:, :, :3])
            grad_transforms = (weights.T @ outer.view(n_vertices, 12 * batch)).view(n_joints, 3, 4, batch)
            grad_transforms = grad_transforms.permute(3, 0, 1, 2)
        if ctx.needs_input_grad[2]:
            grad_vertices = (blended[:, :, :3] * grad[:, :, None]).sum(1).permute(2, 0, 1)
        return None, grad_transforms, grad_vertices


# training runs ``_BlendSkinning``'s written-out backward (False: autograd over ``_blend``)
SKINNING_BACKWARD = True


def blend_skinning(weights: torch.Tensor, transforms: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Linear blend skinning: (V, J) weights, (B, J, 3, 4) joint transforms [R | t] relative to the
    rest pose, (B, V, 3) rest-posed vertices -> (B, V, 3) posed vertices (metres)."""
    needs_grad = torch.is_grad_enabled() and (transforms.requires_grad or vertices.requires_grad)
    if SKINNING_BACKWARD and needs_grad and not weights.requires_grad:
        return _BlendSkinning.apply(weights, transforms, vertices)
    return _blend(weights, transforms, vertices)[2]


def shared_shape_skinning(weights: torch.Tensor, transforms: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
    """Linear blend skinning of G shapes posed L times each: (V, J) weights, (G, L, J, 3, 4) joint
    transforms [R | t], (G, V, 3) rest vertices -> (G, L, V, 3) posed vertices (metres; a view
    of the (G, V, L, 3) product).

    With the rest vertices shared by a shape's frames, sum_j w_vj (R_j x_v + t_j) is one
    (V, 4 J) x (4 J, 3 L) GEMM per shape: the rows are w_vj (x_v, 1), the columns each frame's
    transforms. Its output is a quarter of ``blend_skinning``'s blended (V, 12 B) transforms and
    nothing elementwise follows (forward + backward at 16 windows x 32 frames x 862 vertices:
    docs/model.md). Autograd's backward is two GEMMs of the same size."""
    groups, length, n_joints = transforms.shape[:3]
    homogeneous = torch.cat([vertices, vertices.new_ones(*vertices.shape[:2], 1)], dim=-1)  # (G, V, 4)
    rows = (weights[None, :, :, None] * homogeneous[:, :, None]).reshape(groups, -1, 4 * n_joints)
    columns = transforms.permute(0, 2, 4, 1, 3).reshape(groups, 4 * n_joints, 3 * length)  # (j, c) x (l, a)
    return torch.bmm(rows, columns).view(groups, -1, length, 3).transpose(1, 2)  # a strided view


# a shape's frames skinned by one GEMM (``shared_shape_skinning``); False: ``blend_skinning`` per frame
SHARED_SHAPE_SKINNING = True


def forward_kinematics(rotations: torch.Tensor, rest_joints: torch.Tensor,
                       parents: Sequence[int]) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """Local rotations (B, J, 3, 3) + rest joints (B, J, 3) over the tree ``parents`` (the root's
    -1 first) -> global rotations (B, J, 3, 3), posed joints (B, J, 3) (the root at its rest joint)."""
    global_rotations = [rotations[:, 0]]
    posed_joints = [rest_joints[:, 0]]
    for joint in range(1, len(parents)):
        parent = parents[joint]
        offset = rest_joints[:, joint] - rest_joints[:, parent]
        global_rotations.append(global_rotations[parent] @ rotations[:, joint])
        posed_joints.append(posed_joints[parent] + (global_rotations[parent] @ offset.unsqueeze(-1)).squeeze(-1))
    return torch.stack(global_rotations, dim=1), torch.stack(posed_joints, dim=1)


class BodyModel(nn.Module):
    """Batched, differentiable SMPL-format body model (float32/float64, CPU/CUDA)."""

    def __init__(
        self, data: BodyModelData | None = None, n_betas: int | None = None, dtype: torch.dtype = torch.float32
    ):
        super().__init__()
        data = data or load_body_model_data()
        self.data_path = data.path
        self.meta = dict(data.meta)
        self.digest = data.digest()
        self.n_betas = n_betas or data.n_betas
        if self.n_betas > data.n_betas:
            raise ValueError(f"{data.path}: n_betas={self.n_betas} but the file has {data.n_betas} shape components")
        self.parents: list[int] = [int(p) for p in data.parents]

        def buffer(name: str, array) -> None:
            self.register_buffer(name, torch.as_tensor(array, dtype=dtype), persistent=False)

        buffer("v_template", data.v_template)
        buffer("shapedirs", data.shapedirs[:, :, : self.n_betas])
        buffer("J_regressor", data.J_regressor)
        buffer("weights", data.weights)
        self.register_buffer("faces", torch.as_tensor(data.faces, dtype=torch.long), persistent=False)
        if data.posedirs is not None:
            # (9 (J-1), V * 3), the layout used for one matmul per batch
            buffer("posedirs", data.posedirs.reshape(-1, data.posedirs.shape[2]).T)
        else:
            self.posedirs = None
        # joints regressed from the shape blend shapes: J(beta) = J_template + J_shapedirs @ beta
        self.register_buffer("J_template", self.J_regressor @ self.v_template, persistent=False)
        self.register_buffer(
            "J_shapedirs", torch.einsum("jv,vcs->jcs", self.J_regressor, self.shapedirs), persistent=False
        )

    @classmethod
    def from_file(cls, path: str | os.PathLike | None = None, **kwargs) -> BodyModel:
        """Load an SMPL-format ``.npz``/``.pkl`` (None: ``$LIVEHPS_BODY_MODEL`` or the embedded model)."""
        return cls(load_body_model_data(path), **kwargs)

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    @property
    def n_vertices(self) -> int:
        return self.v_template.shape[0]

    def _check_betas(self, betas: torch.Tensor | None, batch: int) -> torch.Tensor:
        """(G, n_betas) betas, G dividing ``batch``: each run of batch / G frames shares one shape."""
        if betas is None:
            return self.v_template.new_zeros(1, self.n_betas)
        if betas.dim() != 2 or betas.shape[0] == 0 or batch % betas.shape[0] or betas.shape[1] > self.n_betas:
            raise ValueError(
                f"betas has shape {tuple(betas.shape)}; expected ({batch}, <= {self.n_betas}), (1, <= {self.n_betas}) "
                f"or (G, <= {self.n_betas}) with G dividing {batch} (each {batch} / G frames in a row share a shape)"
            )
        betas = betas.to(self.v_template.dtype)
        if betas.shape[1] < self.n_betas:
            betas = torch.cat([betas, betas.new_zeros(betas.shape[0], self.n_betas - betas.shape[1])], dim=1)
        return betas

    def rest_joints(self, betas: torch.Tensor) -> torch.Tensor:
        """(B, S) betas -> (B, J, 3) unposed joint positions."""
        return self.J_template + torch.einsum("jcs,bs->bjc", self.J_shapedirs, betas)

    def shaped_vertices(self, betas: torch.Tensor, vertex_ids: torch.Tensor | None = None) -> torch.Tensor:
        """(B, S) betas -> (B, V, 3) unposed vertices (only ``vertex_ids`` when given)."""
        if vertex_ids is None:
            return self.v_template + torch.einsum("vcs,bs->bvc", self.shapedirs, betas)
        return self.v_template[vertex_ids] + torch.einsum("vcs,bs->bvc", self.shapedirs[vertex_ids], betas)

    def forward_kinematics(
        self, rotations: torch.Tensor, rest_joints: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Local rotations (B, J, 3, 3) + rest joints (B, J, 3) -> global rotations, posed joints."""
        return forward_kinematics(rotations, rest_joints, self.parents)

    def forward(
        self,
        pose: torch.Tensor,
        betas: torch.Tensor | None = None,
        transl: torch.Tensor | None = None,
        vertex_ids: torch.Tensor | None = None,
    ) -> BodyOutput:
        """Pose the body.

        pose: (B, J, 3) / (B, 3J) axis-angle radians, (B, J, 6) / (B, 6J) 6D or (B, J, 3, 3),
        global orientation first; betas: (B, S), (1, S) or (G, S) with G dividing B (each B / G
        frames in a row share a shape: a window's frames), S <= n_betas, zero-padded;
        transl: (B, 3) metres; vertex_ids: (K,) to pose only those vertices (joints are exact).
        """
        dtype = self.v_template.dtype
        rotations = to_matrix(pose.to(dtype), self.n_joints)
        batch = rotations.shape[0]
        betas = self._check_betas(betas, batch)
        if transl is not None and tuple(transl.shape) != (batch, 3):
            raise ValueError(f"transl has shape {tuple(transl.shape)}; expected ({batch}, 3)")
        groups, length = betas.shape[0], batch // betas.shape[0]
        rest_joints = self.rest_joints(betas)[:, None].expand(-1, length, -1, -1).reshape(batch, -1, 3)
        vertices = self.shaped_vertices(betas, vertex_ids)  # (G, V, 3)
        weights = self.weights if vertex_ids is None else self.weights[vertex_ids]
        global_rotations, joints = self.forward_kinematics(rotations, rest_joints)
        # rigid transform of each joint relative to the rest pose: x -> R x + (J_posed - R J_rest)
        offsets = joints - (global_rotations @ rest_joints.unsqueeze(-1)).squeeze(-1)
        transforms = torch.cat([global_rotations, offsets.unsqueeze(-1)], dim=-1)  # (B, J, 3, 4)
        transl = None if transl is None else transl.to(dtype)
        if self.posedirs is None and SHARED_SHAPE_SKINNING and groups < batch:
            skinned = shared_shape_skinning(weights, transforms.view(groups, length, -1, 3, 4), vertices)
            vertices = skinned.contiguous().view(batch, -1, 3)
            if transl is not None:
                vertices.add_(transl[:, None])  # in place on the fresh layout: no second allocation
        else:
            vertices = vertices[:, None].expand(-1, length, -1, -1).reshape(batch, -1, 3)
            if self.posedirs is not None:
                eye = torch.eye(3, dtype=dtype, device=rotations.device)
                pose_feature = (rotations[:, 1:] - eye).reshape(batch, -1)
                posedirs = self.posedirs
                if vertex_ids is not None:
                    posedirs = posedirs.view(posedirs.shape[0], -1, 3)[:, vertex_ids].reshape(posedirs.shape[0], -1)
                vertices = vertices + (pose_feature @ posedirs).reshape(batch, -1, 3)
            vertices = blend_skinning(weights, transforms, vertices)
            if transl is not None:
                vertices = vertices + transl[:, None]
        if transl is not None:
            joints = joints + transl[:, None]
        return BodyOutput(vertices, joints, global_rotations, rest_joints)


def posed(body: BodyModel, poses: np.ndarray, betas: np.ndarray, trans: np.ndarray) -> dict[str, np.ndarray]:
    """(T, 24, 3) axis-angle poses on (T, 10) betas at (T, 3) translations (m) -> float64 numpy
    ``joints`` (T, 24, 3), ``vertices`` (T, V, 3), global ``rotations`` and ``local_rotations``
    (T, 24, 3, 3): the one posing helper of evaluation, validation, diagnostics and the demo."""
    from livehps.rotations import axis_angle_to_matrix

    with torch.no_grad():
        local = axis_angle_to_matrix(torch.as_tensor(poses, dtype=torch.float32))
        out = body(local, torch.as_tensor(betas, dtype=torch.float32), torch.as_tensor(trans, dtype=torch.float32))
    return {"joints": out.joints.numpy().astype(np.float64), "vertices": out.vertices.numpy().astype(np.float64),
            "rotations": out.joint_rotations.numpy().astype(np.float64),
            "local_rotations": local.numpy().astype(np.float64)}  # fmt: skip
