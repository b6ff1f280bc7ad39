"""Building blocks: MLPs, PointNet, sinusoidal positional encoding."""

from __future__ import annotations

import math

import torch
from torch import nn


def mlp(dims: list[int] | tuple[int, ...], final_activation: bool = False) -> nn.Sequential:
    """Linear layers with ReLU between them (and after the last one if asked)."""
    layers: list[nn.Module] = []
    for index, (a, b) in enumerate(zip(dims[:-1], dims[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if index < len(dims) - 2 or final_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def sinusoidal_encoding(length: int, dim: int, device=None, dtype=None) -> torch.Tensor:
    """(length, dim) transformer positional encoding."""
    position = torch.arange(length, device=device, dtype=torch.float32)[:, None]
    frequency = torch.exp(torch.arange(0, dim, 2, device=device, dtype=torch.float32) * (-math.log(10000.0) / dim))
    encoding = torch.zeros(length, dim, device=device)
    encoding[:, 0::2] = torch.sin(position * frequency)
    encoding[:, 1::2] = torch.cos(position * frequency[: dim // 2])
    return encoding.to(dtype) if dtype is not None else encoding


class TNet(nn.Module):
    """PointNet's learned k x k transform, initialised to the identity."""

    def __init__(self, k: int):
        super().__init__()
        self.k = k
        self.features = nn.Sequential(
            nn.Conv1d(k, 64, 1), nn.BatchNorm1d(64), nn.ReLU(),
            nn.Conv1d(64, 128, 1), nn.BatchNorm1d(128), nn.ReLU(),
            nn.Conv1d(128, 512, 1), nn.BatchNorm1d(512), nn.ReLU(),
        )  # fmt: skip
        self.head = mlp([512, 256, k * k])
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, k, P) -> (N, k, k)."""
        transform = self.head(self.features(x).amax(-1)).view(-1, self.k, self.k)
        return transform + torch.eye(self.k, device=x.device, dtype=transform.dtype)


class PointNet(nn.Module):
    """Per-frame PointNet: (N, P, 3) points -> per-point features (N, P, C) and a global (N, F) one."""

    def __init__(self, point_dims: tuple[int, ...], feature_dim: int, input_transforms: bool = False):
        super().__init__()
        self.input_transform = TNet(3) if input_transforms else None
        self.feature_transform = TNet(point_dims[0]) if input_transforms else None
        dims = [3, *point_dims]
        self.point_layers = nn.ModuleList(
            nn.Sequential(nn.Conv1d(a, b, 1), nn.BatchNorm1d(b), nn.ReLU())
            for a, b in zip(dims[:-1], dims[1:], strict=True)
        )
        self.global_layer = nn.Sequential(nn.Conv1d(dims[-1], feature_dim, 1), nn.BatchNorm1d(feature_dim))
        self.point_dim = dims[-1]

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = points.transpose(1, 2)  # (N, 3, P)
        if self.input_transform is not None:
            x = torch.bmm(self.input_transform(x).transpose(1, 2), x)
        for index, layer in enumerate(self.point_layers):
            x = layer(x)
            if index == 0 and self.feature_transform is not None:
                x = torch.bmm(self.feature_transform(x).transpose(1, 2), x)
        point_features = x.transpose(1, 2)
        return point_features, self.global_layer(x).amax(-1)
