"""The paper's losses (Eqs. 3-11) with its weights.

``sse``: squared error summed over joints / coordinates, averaged over windows and frames
(the paper writes sums over t; the mean keeps the weights independent of the window length).
The distillation term is KL(softmax(F_gt) || softmax(F_pc)) over the 1024 (F) feature channels:
Eq. 6 needs positive, normalised features, which the softmax gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as functional


@dataclass
class LossWeights:
    distillation: float = 1e3  # lambda1
    tbt_joints: float = 1.0  # lambda2
    tbt_translation: float = 1.0  # lambda3
    velocity: float = 1.0  # Eq. 9
    velocity_translation: float = 1.0
    kpo_joints: float = 1.0  # lambda4
    kpo_translation: float = 1.0  # lambda5
    smpl_joints: float | None = None  # lambda6 = 100 / N_J
    smpl_vertices: float | None = None  # lambda7 = 100 / N_V
    pose: float = 0.2  # lambda8 = 1/5
    shape: float = 1.0  # lambda9
    # beyond the paper: "squared" (the paper's L2 loss) or "euclidean" (the per-joint distance, J Err's
    # own measure) for the joint terms of the tracker, the KPO and the solver (TrainConfig.joint_loss)
    joint_error: str = "squared"
    # beyond the paper: the KPO's and the solver's joint terms also score the joints' second
    # differences over time (acceleration, m per frame^2), at this share of each term's own weight
    # (0: the paper; TrainConfig.accel_loss)
    acceleration: float = 0.0

    def __post_init__(self) -> None:
        if self.joint_error not in ("squared", "euclidean"):
            raise ValueError(f"joint loss {self.joint_error!r}: use squared or euclidean")
        if self.acceleration < 0:
            raise ValueError(f"acceleration loss weight {self.acceleration}: must be >= 0")


def masked_mean(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Mean of (B, L) ``values`` over the frames where ``mask`` (B, L) holds (0 if none does)."""
    if mask is None:
        return values.mean()
    weights = mask.to(values.dtype)
    return (values * weights).sum() / weights.sum().clamp_min(1.0)


def sse(prediction: torch.Tensor, target: torch.Tensor, dims: int, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Squared error summed over the last ``dims`` axes, averaged over the (masked) rest."""
    if mask is None:  # one fused pass forward and backward (the vertex loss: 2.8 vs 6-7 ms at 16 windows)
        prediction, target = torch.broadcast_tensors(prediction, target)
        frames = math.prod(prediction.shape[: prediction.dim() - dims])
        return functional.mse_loss(prediction, target, reduction="sum") / frames
    error = (prediction - target).square()
    return masked_mean(error.flatten(error.dim() - dims).sum(-1), mask)


def joint_distance(prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """(..., J, 3) -> Euclidean distance summed over the joints, averaged over the (masked) rest; smoothed
    within 1 mm of zero (sqrt(d^2 + eps^2) - eps) so that its gradient is defined there. Under a
    two-sided doubt (front or back) the squared error's optimum is the average of both, a collapsed
    body; the distance's is the likelier side, as J Err scores it."""
    eps = 1e-3
    distance = ((prediction - target).square().sum(-1) + eps * eps).sqrt() - eps
    return masked_mean(distance.sum(-1), mask)


def joint_error(prediction: torch.Tensor, target: torch.Tensor, weights: LossWeights) -> torch.Tensor:
    """A joint term (B, L, J, 3) as ``weights.joint_error`` asks."""
    if weights.joint_error == "euclidean":
        return joint_distance(prediction, target)
    return sse(prediction, target, 2)


def second_difference(joints: torch.Tensor) -> torch.Tensor:
    """(B, L, J, 3) -> (B, L - 2, J, 3): x(t+1) - 2 x(t) + x(t-1), metres per frame^2."""
    return joints[:, 2:] - 2 * joints[:, 1:-1] + joints[:, :-2]


def joint_terms(prediction: torch.Tensor, target: torch.Tensor, weights: LossWeights) -> torch.Tensor:
    """A joint term (B, L, J, 3), plus its acceleration share when ``weights.acceleration`` > 0."""
    error = joint_error(prediction, target, weights)
    if weights.acceleration and prediction.shape[1] > 2:
        error = error + weights.acceleration * joint_error(
            second_difference(prediction), second_difference(target), weights
        )
    return error


def distillation(teacher_feature: torch.Tensor, student_feature: torch.Tensor,
                 mask: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
    """KL(softmax(teacher) || softmax(student)) per frame, averaged over the frames where the
    teacher saw the person (teacher detached)."""
    teacher = functional.log_softmax(teacher_feature.detach().float(), dim=-1)
    student = functional.log_softmax(student_feature.float(), dim=-1)
    return masked_mean((teacher.exp() * (teacher - student)).sum(-1), mask)


def guidance_loss(guided: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Eqs. 3-4: the guidance network's joints and offset, in its own (GT-sampled) frame, on the
    frames with at least one human point (the others carry no information for it)."""
    joints = guided["joints"] + batch["human_loc"][:, :, None]
    translation = batch["human_loc"] - guided["offset"]
    seen = batch["has_human"]
    return {
        "guidance_joints": sse(joints, batch["joints"], 2, seen),
        "guidance_translation": sse(translation, batch["translation"], 1, seen),
    }


def network_losses(
    out: dict[str, torch.Tensor],
    batch: dict[str, torch.Tensor],
    gt_vertices: torch.Tensor | None,
    weights: LossWeights,
    terms: set[str],
    teacher_feature: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """Weighted loss terms of the requested groups: distill, tbt, nvp, kpo, smpl."""
    losses: dict[str, torch.Tensor] = {}
    if "distill" in terms and teacher_feature is not None:
        losses["distillation"] = weights.distillation * distillation(
            teacher_feature, out["feature"], batch["has_human"]
        )
    if "tbt" in terms:
        losses["tbt_joints"] = weights.tbt_joints * joint_error(out["joints_tbt"], batch["joints"], weights)
        losses["tbt_translation"] = weights.tbt_translation * sse(out["translation_tbt"], batch["translation"], 1)
    if "nvp" in terms and "velocity" in out:
        velocity = batch["joints"][:, 1:] - batch["joints"][:, :-1]
        losses["velocity"] = weights.velocity * sse(out["velocity"][:, :-1], velocity, 2)
        if "velocity_translation" in out:  # absent when another estimator gives the translation
            velocity_t = batch["translation"][:, 1:] - batch["translation"][:, :-1]
            losses["velocity_translation"] = weights.velocity_translation * sse(
                out["velocity_translation"][:, :-1], velocity_t, 1
            )
    if "kpo" in terms and ("velocity" in out or "joints_refined" in out):
        losses["kpo_joints"] = weights.kpo_joints * joint_terms(out["joints_kpo"], batch["joints"], weights)
        losses["kpo_translation"] = weights.kpo_translation * sse(out["translation_kpo"], batch["translation"], 1)
    if "smpl" in terms:
        n_joints, n_vertices = out["smpl_joints"].shape[2], out["vertices"].shape[2]
        joint_weight = weights.smpl_joints if weights.smpl_joints is not None else 100.0 / n_joints
        vertex_weight = weights.smpl_vertices if weights.smpl_vertices is not None else 100.0 / n_vertices
        losses["smpl_joints"] = joint_weight * joint_terms(out["smpl_joints"], batch["joints"], weights)
        if gt_vertices is not None:
            losses["smpl_vertices"] = vertex_weight * sse(out["vertices"], gt_vertices, 2)
        losses["pose"] = weights.pose * sse(out["rot6d"], batch["rot6d"], 2)
        losses["shape"] = weights.shape * sse(out["betas"], batch["betas"], 1)
    return losses
