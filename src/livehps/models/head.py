"""The tail every model shares: 6D rotations + betas + pelvis position -> the body model, and the
inference API (``infer``) and bf16 weight casting."""

from __future__ import annotations

from typing import TypedDict

import torch
from torch import nn

from livehps.body import BodyModel
from livehps.body.skeleton import N_JOINTS
from livehps.models import frames
from livehps.rotations import matrix_to_axis_angle, matrix_to_rot6d, rot6d_to_matrix


class _EveryModelOutput(TypedDict):
    """The keys every model's ``forward`` returns, for B windows of L frames (metres, world frame;
    J = 24 joints, V vertices, F the frame-feature width). The stages' losses read these keys."""

    feature: torch.Tensor  # (B, L, F) per-frame feature
    joints_tbt: torch.Tensor  # (B, L, J, 3) the body tracker's joints
    translation_tbt: torch.Tensor  # (B, L, 3) the tracker's pelvis position T
    joints_kpo: torch.Tensor  # (B, L, J, 3) the refined joints the solver reads (= joints_tbt without a refiner)
    translation_kpo: torch.Tensor  # (B, L, 3) the refined pelvis position
    offset_kpo: torch.Tensor  # (B, L, 3) Loc - translation_kpo
    rot6d: torch.Tensor  # (B, L, J, 6) the solver's rotations, global orientation first
    rotmat: torch.Tensor  # (B, L, J, 3, 3) the same as matrices
    betas: torch.Tensor  # (B, n_betas) one shape per window
    smpl_trans: torch.Tensor  # (B, L, 3) SMPL translation (the pelvis minus its rest position)
    smpl_joints: torch.Tensor  # (B, L, J, 3) the body model's joints
    vertices: torch.Tensor  # (B, L, V, 3) the body model's vertices (the ``vertex_ids`` subset)


class ModelOutput(_EveryModelOutput, total=False):
    """``forward``'s output: the keys of every model plus those only some models have."""

    offset_tbt: torch.Tensor  # (B, L, 3) Loc - translation_tbt, where a tracker predicts it
    velocity: torch.Tensor  # (B, L, J, 3) NVP joint velocities per frame (LiveHPS++)
    velocity_translation: torch.Tensor  # (B, L, 3) NVP translation velocity (LiveHPS++)
    joints_refined: torch.Tensor  # (B, L, J, 3) LiveHPS's refinement block output


class Inference(TypedDict):
    """What ``infer`` returns (float32): pose as axis-angle (B, L, J, 3), 6D and matrices, betas
    (B, n_betas), SMPL ``trans`` and the pelvis ``translation`` (B, L, 3), joints, vertices."""

    pose_axis_angle: torch.Tensor
    pose_6d: torch.Tensor
    rotmat: torch.Tensor
    betas: torch.Tensor
    trans: torch.Tensor
    translation: torch.Tensor
    joints: torch.Tensor
    vertices: torch.Tensor
    joints_kpo: torch.Tensor  # the network's refined joints before the solver (what --refine fits to)


class BodyModelHead(nn.Module):
    """The base of every model: ``pose_body`` (SMPL joints/vertices from 6D rotations, betas and
    the pelvis position), ``infer`` and ``cast_weights``. Models set ``self.body`` and
    ``self.config`` and declare their contract as class attributes:

    - ``inputs``: what ``forward`` reads besides the points and Loc (``"imu"``: IMU readings, LIP);
    - ``trainable``: the module attributes a training stage may name (``train:`` in a train
      config); a variant may leave some None (an ablation without them);
    - ``partial_forward``: ``forward(..., until=...)`` stops after the last module a loss reads;
    - ``forward(points, loc, vertex_ids=None, **inputs) -> ModelOutput`` (the keys above; a
      partial forward returns the keys up to its stage).
    """

    body: BodyModel
    inputs: tuple[str, ...] = ()
    trainable: tuple[str, ...] = ()
    partial_forward: bool = False
    output_frames: bool = False  # forward(..., only_frames=...) poses only those frames (``infer`` slices otherwise)
    refinement = None  # models/refine.Refinement, set by capture.load_model(refine=True); run_windows applies it
    mirror = False  # run_windows also runs each window mirrored and blends it in (--mirror)
    segmenter = None  # models/segmenter.HumanSegmenter, set by ``use_segmenter``
    gate = None  # models/segmenter.BodyGate: the segmentation checked against this network's body (--gate)

    @property
    def uses_imu(self) -> bool:
        return "imu" in self.inputs

    def use_segmenter(self, segmenter: nn.Module | None) -> None:
        """Capture and evaluation feed this model only the points ``segmenter`` keeps (None: all).
        Held outside the module tree: its weights are not the network's and stay out of its
        checkpoints and ``state_dict``."""
        self.__dict__["segmenter"] = segmenter

    def to_model_frame(self, points: torch.Tensor, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor,
                                                                              torch.Tensor | None]:  # fmt: skip
        """(points, loc, rotation to the world) in the frame the model predicts in (``config.frame``):
        unchanged and None for ``world``; rotated about Z by minus the window's sensor azimuth for
        ``sensor`` (points are centred per frame, so rotating them about Z keeps them centred)."""
        if getattr(self.config, "frame", "world") != "sensor":
            return points, loc, None
        yaw = frames.sensor_yaw(loc.float())
        to_model = frames.yaw_matrix(-yaw)
        return frames.rotate_points(points, to_model), frames.rotate_points(loc, to_model), frames.yaw_matrix(yaw)

    def solver_joints(self, joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(B, L, 24, 3) joints -> (pelvis-relative joints as the solver reads them, torso frame or
        None): in the torso frame (``config.solver_frame = "torso"``) or as they are."""
        local = joints - joints[:, :, :1]
        if getattr(self.config, "solver_frame", "input") != "torso":
            return local, None
        rest = self.body.rest_joints(torch.zeros(1, self.body.n_betas, dtype=self.body.v_template.dtype))[0]
        torso = frames.torso_frame(local, rest - rest[:1])
        return local @ torso, torso  # row vectors: torso^T @ x

    @staticmethod
    def root_from_torso(rot6d: torch.Tensor, torso: torch.Tensor | None) -> torch.Tensor:
        """(B, L, 24, 6) solver outputs in the torso frame -> rotations: each output is a residual
        about the identity (a zero output is the rest pose, not a random rotation), and the root's
        is composed with the torso frame."""
        if torso is None:
            return rot6d
        rot6d = rot6d + matrix_to_rot6d(torch.eye(3, dtype=rot6d.dtype, device=rot6d.device))
        root = torso @ rot6d_to_matrix(rot6d[:, :, 0])
        return torch.cat([matrix_to_rot6d(root)[:, :, None], rot6d[:, :, 1:]], dim=2)

    def pose_body(self, rot6d: torch.Tensor, betas: torch.Tensor, translation: torch.Tensor,
                  vertex_ids: torch.Tensor | None = None,
                  to_world: torch.Tensor | None = None) -> dict[str, torch.Tensor]:  # fmt: skip
        """SMPL joints and vertices of (B, L, 24, 6) rotations, (B, 10) betas and the (B, L, 3) pelvis;
        with ``to_world`` (B, 3, 3), the rotations and pelvis given in a window's frame are posed in
        the world: the rotation turns the root and the pelvis, not every vertex after skinning
        (``frames.outputs_to_world(..., posed_in_world=True)`` then leaves these outputs alone)."""
        batch, length = rot6d.shape[:2]
        rotmat = rot6d_to_matrix(rot6d)
        if to_world is not None:
            rot6d, rotmat = frames.root_to_world(rot6d, rotmat, to_world)
            translation = frames.rotate_points(translation, to_world)
        n_frames = batch * length
        pelvis_rest = self.body.rest_joints(betas.to(self.body.v_template.dtype))[:, 0]  # (B, 3)
        smpl_trans = (translation - pelvis_rest[:, None].to(translation.dtype)).reshape(n_frames, 3)
        # the window's betas, not each frame's: its frames share one shape (one skinning GEMM each)
        posed = self.body(rotmat.reshape(n_frames, N_JOINTS, 3, 3), betas, smpl_trans, vertex_ids)
        return {
            "rot6d": rot6d, "rotmat": rotmat, "betas": betas, "smpl_trans": smpl_trans.view(batch, length, 3),
            "smpl_joints": posed.joints.view(batch, length, N_JOINTS, 3),
            "vertices": posed.vertices.view(batch, length, -1, 3),
        }  # fmt: skip

    def cast_weights(self, dtype: torch.dtype = torch.bfloat16):
        """Network weights to ``dtype`` for inference (the body model stays float32); returns self.
        Casting once beats autocast under inference mode, which re-casts every call."""
        for name, module in self.named_children():
            if name != "body":
                module.to(dtype)
        return self

    @torch.no_grad()
    def infer(self, points: torch.Tensor, loc: torch.Tensor, vertex_ids: torch.Tensor | None = None,
              frames: slice | None = None, **inputs: torch.Tensor) -> Inference:  # fmt: skip
        """points (B, L, 256, 3) centred per frame, loc (B, L, 3) -> pose (axis-angle, 6D, matrices),
        betas, SMPL trans, pelvis translation, joints, vertices, KPO joints (float32); ``vertex_ids`` limits
        the vertices (an empty tensor skips them: capture needs none); ``frames``: the outputs of
        those frames only (``slice(-1, None)``: the newest, as streaming asks); ``inputs``: a
        model's extra inputs (LIP: ``imu`` (B, L, 4, 12))."""
        dtype = next(p for n, p in self.named_parameters() if not n.startswith("body")).dtype
        extra = {key: value.to(dtype) for key, value in inputs.items()}
        if frames is not None and self.output_frames:
            extra["only_frames"] = frames
        out = self.forward(points.to(dtype), loc.to(dtype), vertex_ids, **extra)
        out = {key: value.float() for key, value in out.items()}
        if frames is not None:  # per-frame outputs still of the window's length
            length = points.shape[1]
            out = {key: value[:, frames] if value.dim() > 2 and value.shape[1] == length else value
                   for key, value in out.items()}  # fmt: skip
        return {
            "pose_axis_angle": matrix_to_axis_angle(out["rotmat"]), "pose_6d": out["rot6d"], "rotmat": out["rotmat"],
            "betas": out["betas"], "trans": out["smpl_trans"], "translation": out["translation_kpo"],
            "joints": out["smpl_joints"], "vertices": out["vertices"], "joints_kpo": out["joints_kpo"],
        }  # fmt: skip
