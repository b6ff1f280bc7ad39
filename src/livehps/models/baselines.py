"""The paper's baselines as trainable models with LiveHPS++'s interface (``forward``/``infer``).

- ``livehps`` (LiveHPS, CVPR 2024; REFERENCE section 2): frame-normalised point body tracker
  (PointNet + bi-GRU) -> joint refinement block -> per-frame translation by cross-attention of
  the refined joints to the points -> rotation block (24 x 6D) -> shape block (one beta).
- ``lip`` (LIP, LiDAR-aided inertial poser): LiDAR plus 4 IMUs (forearms, lower legs; simulated
  from the ground truth, ``data/imu.py``): per-frame PointNet feature + an IMU embedding -> bi-GRU
  -> joints and translation offset -> rotation block (24 x 6D) -> shape block. It needs IMU
  readings: evaluation simulates them, capture (points only) refuses the model.
- ``lidarcap`` (LiDARCap, CVPR 2022): PointNet++ set abstraction per frame -> 2-layer bi-GRU ->
  24 joints -> ST-GCN over the SMPL skeleton and time -> 24 x 6D. LiDARCap estimates no shape
  and no translation: betas are the mean shape (zeros) and the pelvis is put at the point mean
  (the paper's "Average" translation baseline).

Outputs use LiveHPS++'s keys so the losses, evaluation and capture code serve every model:
``joints_tbt`` (tracker), ``joints_kpo``/``translation_kpo`` (refined; ``joints_refined`` marks a
model whose refinement is trained with the ``kpo`` loss group), ``rot6d``, ``betas``, ``smpl_*``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from livehps.body import BodyModel
from livehps.body.skeleton import N_JOINTS, PARENTS
from livehps.models import frames
from livehps.models.blocks import BodyTracker, SolverBlock, TranslationAttention
from livehps.models.config import ModelConfig
from livehps.models.head import BodyModelHead, ModelOutput
from livehps.models.layers import mlp
from livehps.models.registry import register
from livehps.preprocess import translation_offset


@register("livehps")
class LiveHPS(BodyModelHead):
    """LiveHPS: tracker -> joint refinement -> translation -> rotation -> shape (frame-normalised)."""

    trainable = ("tracker", "optimizer", "translation", "rotation", "shape")
    partial_forward = True  # forward(..., until=...), as LiveHPS++: a training stage runs what its losses read

    def __init__(self, config: ModelConfig, body: BodyModel | None = None):
        super().__init__()
        self.config = config
        self.body = body or BodyModel()
        self.tracker = BodyTracker(config, use_trajectory=False)
        self.optimizer = SolverBlock(config, 3, pooled=False)  # joint refinement: a residual per joint
        self.translation = TranslationAttention(config)
        self.rotation = SolverBlock(config, 6, pooled=False)
        self.shape = SolverBlock(config, self.body.n_betas, pooled=True)
        nn.init.zeros_(self.optimizer.head[-1].weight)
        nn.init.zeros_(self.optimizer.head[-1].bias)

    def forward(self, points: torch.Tensor, loc: torch.Tensor, vertex_ids: torch.Tensor | None = None,
                until: str = "smpl") -> ModelOutput:  # fmt: skip
        """points (B, L, 256, 3), loc (B, L, 3) -> outputs; ``until`` (``tbt``: the tracker, ``kpo``:
        with the refinement and translation, ``smpl``: everything) stops after that module."""
        points, loc, to_world = self.to_model_frame(points, loc)
        out = self.forward_in_frame(points, loc, vertex_ids, until)
        return out if to_world is None else frames.outputs_to_world(out, to_world)

    def forward_in_frame(self, points: torch.Tensor, loc: torch.Tensor, vertex_ids: torch.Tensor | None,
                         until: str) -> dict[str, torch.Tensor]:  # fmt: skip
        tracked = self.tracker(points, None)
        feature = tracked["feature"]
        joints_local = tracked["joints"]
        out = {"feature": feature, "joints_tbt": joints_local + loc[:, :, None], "translation_tbt": loc}
        if until == "tbt":
            return out
        refined_local = joints_local + self.optimizer(joints_local, feature)
        offset = self.translation(refined_local, points, feature)
        translation = loc - offset
        joints = refined_local + loc[:, :, None]
        out.update(joints_kpo=joints, joints_refined=joints, translation_kpo=translation,
                   offset_kpo=translation_offset(loc, translation))  # fmt: skip
        if until == "kpo":
            return out
        root_relative, torso = self.solver_joints(joints)
        rot6d = self.root_from_torso(self.rotation(root_relative, feature), torso)
        out.update(self.pose_body(rot6d, self.shape(root_relative, feature), translation, vertex_ids))
        return out


@register("lip")
class LIP(BodyModelHead):
    """LiDAR + IMU fusion: IMU features added to the frame's point feature before the bi-GRU."""

    inputs = ("imu",)
    trainable = ("tracker", "imu", "rotation", "shape")

    def __init__(self, config: ModelConfig, body: BodyModel | None = None):
        super().__init__()
        self.config = config
        self.body = body or BodyModel()
        self.tracker = BodyTracker(config, use_trajectory=False)
        self.imu = mlp([4 * 12, config.feature_dim, config.pooled_dim])
        self.rotation = SolverBlock(config, 6, pooled=False)
        self.shape = SolverBlock(config, self.body.n_betas, pooled=True)

    def forward(self, points: torch.Tensor, loc: torch.Tensor, vertex_ids: torch.Tensor | None = None,
                imu: torch.Tensor | None = None) -> ModelOutput:  # fmt: skip
        """points (B, L, P, 3), loc (B, L, 3), imu (B, L, 4, 12) orientation (9) + acceleration (3)."""
        if imu is None:
            raise ValueError("LIP needs IMU readings (imu=(B, L, 4, 12))")
        batch, length, n_points, _ = points.shape
        _, frame = self.tracker.points(points.reshape(batch * length, n_points, 3))
        frame = frame.view(batch, length, -1) + self.imu(imu.flatten(2))
        feature, _ = self.tracker.gru(frame)
        joints = self.tracker.joints(feature).view(batch, length, N_JOINTS, 3) + loc[:, :, None]
        translation = loc - self.tracker.offset(feature)
        out = {"feature": feature, "joints_tbt": joints, "translation_tbt": translation,
               "offset_tbt": loc - translation, "joints_kpo": joints, "translation_kpo": translation,
               "offset_kpo": loc - translation}  # fmt: skip
        root_relative = joints - joints[:, :, :1]
        out.update(self.pose_body(self.rotation(root_relative, feature), self.shape(root_relative, feature),
                                  translation, vertex_ids))  # fmt: skip
        return out


@dataclass
class LiDARCapConfig:
    """LiDARCap sizes. ``sa``: (centroids, radius m, neighbours, MLP widths) per set-abstraction
    level; ``global_mlp``: the group-all level; ``gru_hidden`` per direction; ``gcn_dims`` per
    ST-GCN block; ``temporal_kernel`` frames."""

    name: str = "small"
    window: int = 32
    n_points: int = 256
    sa: tuple = ((64, 0.2, 16, (16, 16, 32)), (32, 0.4, 16, (32, 32, 64)))
    global_mlp: tuple[int, ...] = (64, 128, 128)
    gru_hidden: int = 64
    gru_layers: int = 2
    gcn_dims: tuple[int, ...] = (32, 32)
    temporal_kernel: int = 3
    # "prefix": our inputs are farthest-point-sampled already (livehps.preprocess) and come in selection
    # order, and a prefix of an FPS order is the FPS of that size: the first S points are the
    # centroids (no FPS loop; fpsample's bucket FPS makes this approximate);
    # "fps": run farthest point sampling (for inputs in another order)
    centroids: str = "prefix"


def farthest_point_indices(points: torch.Tensor, count: int) -> torch.Tensor:
    """(N, P, 3) -> (N, count) farthest point sampling from index 0 (deterministic)."""
    n_clouds, n_points, _ = points.shape
    chosen = torch.zeros(n_clouds, count, dtype=torch.long, device=points.device)
    distance = torch.full((n_clouds, n_points), float("inf"), device=points.device, dtype=points.dtype)
    current = torch.zeros(n_clouds, dtype=torch.long, device=points.device)
    rows = torch.arange(n_clouds, device=points.device)
    for k in range(count):
        chosen[:, k] = current
        distance = torch.minimum(distance, (points - points[rows, current][:, None]).square().sum(-1))
        current = distance.argmax(-1)
    return chosen


class SetAbstraction(nn.Module):
    """PointNet++ SA level: FPS centroids, ball query (the ``neighbours`` nearest within ``radius``,
    padded with the nearest), shared MLP on (relative xyz ++ features), max-pool."""

    def __init__(self, centroids: int, radius: float, neighbours: int, in_dim: int, widths: tuple[int, ...],
                 sampling: str = "prefix"):  # fmt: skip
        super().__init__()
        self.centroids, self.radius, self.neighbours, self.sampling = centroids, radius, neighbours, sampling
        dims = [in_dim + 3, *widths]
        self.mlp = nn.Sequential(*[layer for a, b in zip(dims[:-1], dims[1:], strict=True)
                                   for layer in (nn.Conv2d(a, b, 1), nn.BatchNorm2d(b), nn.ReLU())])  # fmt: skip

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz (N, P, 3), features (N, P, C) -> centroid xyz (N, S, 3), features (N, S, widths[-1])."""
        rows = torch.arange(len(xyz), device=xyz.device)[:, None]
        if self.sampling == "prefix":
            centres = xyz[:, : self.centroids]
        else:
            with torch.no_grad():
                centres = xyz[rows, farthest_point_indices(xyz, self.centroids)]
        distance = torch.cdist(centres, xyz)  # (N, S, P)
        nearest = distance.topk(self.neighbours, dim=-1, largest=False)
        neighbour_ids = torch.where(nearest.values <= self.radius, nearest.indices, nearest.indices[..., :1])
        grouped = xyz[rows[:, :, None], neighbour_ids] - centres[:, :, None]  # (N, S, K, 3)
        if features is not None:
            grouped = torch.cat([grouped, features[rows[:, :, None], neighbour_ids]], -1)
        return centres, self.mlp(grouped.permute(0, 3, 1, 2)).amax(-1).transpose(1, 2)


def skeleton_adjacency() -> torch.Tensor:
    """(24, 24) symmetric-normalised adjacency of the SMPL tree with self loops (ST-GCN's A)."""
    adjacency = torch.eye(N_JOINTS)
    for joint, parent in enumerate(PARENTS):
        if parent >= 0:
            adjacency[joint, parent] = adjacency[parent, joint] = 1.0
    degree = adjacency.sum(1).rsqrt()
    return degree[:, None] * adjacency * degree[None]


class STGCNBlock(nn.Module):
    """Spatial graph convolution over the skeleton, then a temporal convolution, residual."""

    def __init__(self, in_dim: int, out_dim: int, kernel: int):
        super().__init__()
        self.register_buffer("adjacency", skeleton_adjacency(), persistent=False)
        self.spatial = nn.Conv2d(in_dim, out_dim, 1)
        self.temporal = nn.Sequential(nn.BatchNorm2d(out_dim), nn.ReLU(),
                                      nn.Conv2d(out_dim, out_dim, (kernel, 1), padding=(kernel // 2, 0)),
                                      nn.BatchNorm2d(out_dim))  # fmt: skip
        self.residual = nn.Conv2d(in_dim, out_dim, 1) if in_dim != out_dim else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, T, 24) -> (B, out, T, 24)."""
        spatial = torch.einsum("bctv,vw->bctw", self.spatial(x), self.adjacency)
        return torch.relu(self.temporal(spatial) + self.residual(x))


@register("lidarcap", config=LiDARCapConfig)
class LiDARCap(BodyModelHead):
    trainable = ("tracker", "rotation")

    def __init__(self, config: LiDARCapConfig, body: BodyModel | None = None):
        super().__init__()
        self.config = config
        self.body = body or BodyModel()
        levels, in_dim = [], 0
        for centroids, radius, neighbours, widths in config.sa:
            levels.append(SetAbstraction(int(centroids), float(radius), int(neighbours), in_dim, tuple(widths),
                                         config.centroids))  # fmt: skip
            in_dim = int(widths[-1])
        self.tracker = nn.ModuleDict({
            "levels": nn.ModuleList(levels),
            "global": mlp([in_dim + 3, *config.global_mlp]),
            "gru": nn.GRU(config.global_mlp[-1], config.gru_hidden, config.gru_layers, batch_first=True,
                          bidirectional=True),
            "joints": mlp([2 * config.gru_hidden, config.gru_hidden, N_JOINTS * 3]),
        })  # fmt: skip
        dims = [3 + 2 * config.gru_hidden, *config.gcn_dims]
        self.rotation = nn.ModuleDict({
            "blocks": nn.ModuleList(STGCNBlock(a, b, config.temporal_kernel)
                                    for a, b in zip(dims[:-1], dims[1:], strict=True)),
            "head": nn.Conv2d(dims[-1], 6, 1),
        })  # fmt: skip

    def forward(self, points: torch.Tensor, loc: torch.Tensor,
                vertex_ids: torch.Tensor | None = None) -> ModelOutput:  # fmt: skip
        batch, length, n_points, _ = points.shape
        xyz, features = points.reshape(batch * length, n_points, 3), None
        for level in self.tracker["levels"]:
            xyz, features = level(xyz, features)
        frame = self.tracker["global"](torch.cat([xyz, features], -1)).amax(1).view(batch, length, -1)
        feature, _ = self.tracker["gru"](frame)
        joints_local = self.tracker["joints"](feature).view(batch, length, N_JOINTS, 3)
        tokens = torch.cat([joints_local - joints_local[:, :, :1], feature[:, :, None].expand(-1, -1, N_JOINTS, -1)],
                           -1).permute(0, 3, 1, 2)  # fmt: skip
        for block in self.rotation["blocks"]:
            tokens = block(tokens)
        rot6d = self.rotation["head"](tokens).permute(0, 2, 3, 1)
        rot6d = rot6d + torch.tensor([1.0, 0.0, 0.0, 1.0, 0.0, 0.0], device=rot6d.device, dtype=rot6d.dtype)
        joints = joints_local + loc[:, :, None]
        translation = loc  # "Average": LiDARCap has no translation branch
        betas = torch.zeros(batch, self.body.n_betas, device=points.device, dtype=points.dtype)
        out = {"feature": feature, "joints_tbt": joints, "translation_tbt": translation,
               "joints_kpo": joints, "translation_kpo": translation, "offset_kpo": torch.zeros_like(loc)}  # fmt: skip
        out.update(self.pose_body(rot6d, betas, translation, vertex_ids))
        return out
