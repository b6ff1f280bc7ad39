"""Building blocks shared by LiveHPS++ and the baselines: the point-cloud body tracker, the
translation attention and the transformer solver block (``config``: ``ModelConfig``)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from livehps.body.skeleton import N_JOINTS
from livehps.models.config import ModelConfig
from livehps.models.layers import PointNet, fast_attention, mlp, sinusoidal_encoding


class BodyTracker(nn.Module):
    """PointNet -> bidirectional GRU -> (+ trajectory MLP, fusion MLP) -> joints and offset.

    The learning network and the guidance network (same class, own weights) of Sec. 3.2.
    """

    def __init__(self, config: ModelConfig, use_trajectory: bool):
        super().__init__()
        width = config.feature_dim
        hidden = config.gru_units
        self.points = PointNet(config.point_dims, config.pooled_dim, config.input_transforms)
        self.gru = nn.GRU(config.pooled_dim, hidden, batch_first=True, bidirectional=True)
        self.trajectory = (
            mlp([3, config.trajectory_dim, config.trajectory_dim], final_activation=True) if use_trajectory else None
        )
        self.fusion = mlp([2 * hidden + config.trajectory_dim, width, width]) if use_trajectory else None
        self.joints = mlp([width, *config.joint_decoder_dims, N_JOINTS * 3])
        self.offset = mlp([width, width // 4, 3])

    def forward(self, points: torch.Tensor, trajectory: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """points (B, L, P, 3) normalised; trajectory (B, L, 3) -> feature (B, L, F) (fused with the
        trajectory; ``temporal_feature`` before the fusion), point features (B, L, P, C) (as
        ``layers.PackedRows`` where the PointNet packs the distinct points), joints
        (B, L, 24, 3) and offset (B, L, 3) in the normalised frame."""
        batch, length, n_points, _ = points.shape
        point_features, global_features = self.points(points.reshape(batch * length, n_points, 3), packed=True)
        temporal_feature, _ = self.gru(global_features.view(batch, length, -1))
        feature = temporal_feature
        if self.fusion is not None:
            feature = self.fusion(torch.cat([temporal_feature, self.trajectory(trajectory)], dim=-1))
        return {
            "feature": feature,
            "temporal_feature": temporal_feature,
            "point_features": point_features.view(batch, length, n_points, -1),
            "joints": self.joints(feature).view(batch, length, N_JOINTS, 3),
            "offset": self.offset(feature),
        }


class TranslationAttention(nn.Module):
    """LiveHPS's translation head: queries = refined joints ++ frame feature, keys = points ++
    frame feature, one transformer decoder layer, per-joint MLP, flattened MLP -> offset (3,)."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        d = config.attention_dim
        self.embed = mlp([3 + config.feature_dim, 4 * d, d])  # shared by queries and keys
        self.decoder = nn.TransformerDecoderLayer(d, config.attention_heads, 16 * d, dropout=config.dropout,
                                                  batch_first=True)  # fmt: skip
        self.per_joint = mlp([d, d // 2, d // 4], final_activation=True)
        self.head = mlp([N_JOINTS * (d // 4), 4 * d, 2 * d, 3])
        fast_attention(self)

    def forward(self, joints: torch.Tensor, points: torch.Tensor, feature: torch.Tensor) -> torch.Tensor:
        """joints (B, L, 24, 3) and points (B, L, P, 3) in the frame's normalised coordinates,
        feature (B, L, F) -> offset Loc - T (B, L, 3)."""
        batch, length, n_points = points.shape[:3]
        frame = feature[:, :, None]
        queries = self.embed(torch.cat([joints, frame.expand(-1, -1, N_JOINTS, -1)], -1))
        keys = self.embed(torch.cat([points, frame.expand(-1, -1, n_points, -1)], -1))
        decoded = self.decoder(queries.flatten(0, 1), keys.flatten(0, 1))
        return self.head(self.per_joint(decoded).reshape(batch, length, -1))


class SolverBlock(nn.Module):
    """LiveHPS's pose-optimizer block: temporal transformer over frames, then a spatial one over joints."""

    def __init__(self, config: ModelConfig, out_dim: int, pooled: bool):
        super().__init__()
        t, s, e = config.temporal_dim, config.spatial_dim, config.joint_embed
        self.pooled = pooled
        self.temporal_in = nn.Linear(N_JOINTS * 3 + config.feature_dim, t)
        self.temporal = nn.TransformerEncoder(
            nn.TransformerEncoderLayer(
                t, config.solver_heads, config.temporal_ff, dropout=config.dropout, batch_first=True
            ),
            config.solver_layers,
        )
        self.to_joints = nn.Linear(t, N_JOINTS * e)
        self.spatial_in = nn.Linear(e + 3 + config.feature_dim, s)
        self.joint_embedding = nn.Parameter(torch.zeros(N_JOINTS, s))
        self.spatial = nn.TransformerEncoder(
            nn.TransformerEncoderLayer(
                s, config.solver_heads, config.spatial_ff, dropout=config.dropout, batch_first=True
            ),
            config.solver_layers,
        )
        self.head = mlp([s, s // 2, s // 4, out_dim])
        nn.init.normal_(self.joint_embedding, std=0.02)
        fast_attention(self)

    def forward(self, joints: torch.Tensor, feature: torch.Tensor, frames: slice | None = None) -> torch.Tensor:
        """joints (B, L, 24, 3) root-relative, feature (B, L, F) -> (B, L, 24, out) or pooled (B, out);
        ``frames``: only those frames' outputs (the temporal transformer still reads every frame)."""
        batch, length = joints.shape[:2]
        x = self.temporal_in(torch.cat([joints.flatten(2), feature], -1))
        x = self.temporal(x + sinusoidal_encoding(length, x.shape[-1], x.device, x.dtype))
        if frames is not None and not self.pooled:
            x, joints, feature = x[:, frames], joints[:, frames], feature[:, frames]
            length = x.shape[1]
        per_joint = self.to_joints(x).view(batch, length, N_JOINTS, -1)
        tokens = self.spatial_tokens(per_joint, joints, feature)
        tokens = self.spatial((tokens + self.joint_embedding).view(batch * length, N_JOINTS, -1))
        tokens = tokens.view(batch, length, N_JOINTS, -1)
        if self.pooled:
            return self.head(tokens.amax(dim=(1, 2)))
        return self.head(tokens)

    def spatial_tokens(self, per_joint: torch.Tensor, joints: torch.Tensor, feature: torch.Tensor) -> torch.Tensor:
        """``spatial_in`` of [per-joint embedding, joint, frame feature] (B, L, 24, s), with the
        frame feature's share computed once per frame rather than for each of the 24 joints (the
        same numbers; ~10 % of a paper-sized solver's work)."""
        weight = self.spatial_in.weight
        joint_part = weight[:, : per_joint.shape[-1] + 3]
        frame_part = weight[:, per_joint.shape[-1] + 3 :]
        per_frame = F.linear(feature, frame_part, self.spatial_in.bias)
        return F.linear(torch.cat([per_joint, joints], -1), joint_part) + per_frame[:, :, None]
