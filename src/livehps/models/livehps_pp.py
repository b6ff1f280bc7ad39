"""LiveHPS++ (Sec. 3): Trajectory-guided Body Tracker, Noise-insensitive Velocity Predictor,
Kinematic-aware Pose Optimizer and the attention-based SMPL solver.

Shapes: B windows of L frames, P = 256 points, J = 24 joints; metres. ``ref`` is the origin the
tracker predicts in: the frame's point mean ``Loc(t)`` (trajectory / frame normalisation) or the
first frame's (sequence normalisation). "Translation" T is the global pelvis joint position (as
the LiveHPS code's target); SMPL's ``trans`` follows as T - J_pelvis(betas). Choices the paper
leaves open are listed in docs/model.md.
"""

from __future__ import annotations

import torch
from torch import nn

from livehps.body import BodyModel
from livehps.body.skeleton import N_JOINTS
from livehps.models import frames
from livehps.models.blocks import BodyTracker, SolverBlock, TranslationAttention
from livehps.models.config import ModelConfig
from livehps.models.head import BodyModelHead, ModelOutput
from livehps.models.layers import PackedRows, fast_attention, linear, mlp, sinusoidal_encoding
from livehps.models.registry import register
from livehps.preprocess import trajectory as trajectory_of
from livehps.preprocess import translation_offset


class VelocityPredictor(nn.Module):
    """NVP (Sec. 3.3): each joint and the translation query their frame's points by cross-attention,
    a temporal transformer per token follows, and a head gives K(n, t) = J(n, t+1) - J(n, t)."""

    # on packed points, attend over each frame's distinct points once (``FastAttention.forward_distinct``)
    distinct_keys = True

    def __init__(self, config: ModelConfig, point_dim: int):
        super().__init__()
        d = config.attention_dim
        self.query = nn.Linear(3 + config.feature_dim, d)
        self.token = nn.Parameter(torch.zeros(N_JOINTS + 1, d))
        self.key = nn.Linear(3 + point_dim, d)
        self.cross = nn.MultiheadAttention(d, config.attention_heads, batch_first=True)
        self.temporal = nn.TransformerEncoder(
            nn.TransformerEncoderLayer(d, config.attention_heads, 2 * d, dropout=config.dropout, batch_first=True), 1
        )
        self.head = mlp([d, d, 3])
        nn.init.normal_(self.token, std=0.02)
        fast_attention(self)

    def forward(self, positions: torch.Tensor, feature: torch.Tensor, points: torch.Tensor,
                point_features: torch.Tensor | PackedRows) -> torch.Tensor:  # fmt: skip
        """positions (B, L, 25, 3) joints + translation (or 24: joints only) in the normalised frame ->
        velocities of the same shape."""
        batch, length, tokens, _ = positions.shape
        queries = self.query(torch.cat([positions, feature[:, :, None].expand(-1, -1, tokens, -1)], -1))
        queries = queries + self.token[:tokens]
        # key(cat[point, feature]) with its weight split: no (B, L, P, 3 + C) copy of the features
        weight, n_points = self.key.weight, points.shape[2]
        packed = isinstance(point_features, PackedRows)  # the keys of the distinct points, then unpacked
        rows = point_features.rows if packed else point_features.reshape(-1, point_features.shape[-1])
        coordinates = points.reshape(-1, 3)
        if packed:
            coordinates = coordinates.index_select(0, point_features.distinct.index)
        keys = linear(rows, weight[:, 3:], self.key.bias)
        keys = keys.addmm_(coordinates, weight[:, :3].T)  # in place: the 3 coordinates' share
        queries = queries.reshape(batch * length, tokens, -1)
        if packed and self.distinct_keys:
            attended = self.cross.forward_distinct(queries, keys, point_features.distinct)
        else:
            if packed:
                keys = keys.index_select(0, point_features.distinct.inverse)
            keys = keys.view(batch * length, n_points, -1)
            attended, _ = self.cross(queries, keys, keys, need_weights=False)
        attended = (
            (queries + attended).view(batch, length, tokens, -1).transpose(1, 2).reshape(batch * tokens, length, -1)
        )
        attended = attended + sinusoidal_encoding(length, attended.shape[-1], attended.device, attended.dtype)
        temporal = self.temporal(attended).view(batch, tokens, length, -1).transpose(1, 2)
        return self.head(temporal)


class _CandidateAttention(torch.autograd.Function):
    """The KPO's candidate scoring, one window at a time: hidden = relu(source + target + step)
    (L_j, 25, L_i, d) per window, logits = (hidden . query_weight + query_bias) * scale, weights =
    the masked softmax over the sources L_i, pooled = weights @ hidden. Returns (weights (B, L_j,
    25, L_i), pooled (B, L_j, 25, d)). The (B, L_j, 25, L_i, d) hidden tensor (52 MB for 16 windows
    of 32 frames) is never stored: each window's 3 MB slice stays in cache and the backward
    recomputes it, where autograd made ~12 passes over the whole tensor in memory (forward and
    backward 1.2-1.4x at 16 windows, 2 threads: ``bench/kpo.py``). The same numbers as the
    unfused formula up to rounding (``PoseOptimizer.fused = False``; tested). Used where a
    gradient is taken: without one, the formula was as fast."""

    @staticmethod
    def forward(ctx, source, target, step, query_weight, query_bias, mask, scale):  # noqa: ANN001, ANN205
        """source (B, 1, 25, L_i, d), target (B, L_j, 25, 1, d), step (1, L_j, 1, L_i, d),
        query_weight (B, L_j, 25, d), query_bias (B, L_j, 25), mask (1, L_j, 1, L_i) bool."""
        batch, length, tokens = target.shape[:3]
        weights = source.new_empty(batch, length, tokens, source.shape[3])
        pooled = source.new_empty(batch, length, tokens, source.shape[4])
        for window in range(batch):
            hidden = torch.add(source[window], target[window]).add_(step[0]).relu_()
            # row vector x transposed matrix, not matrix x column vector: 4.5x faster on CPU here
            logits = (query_weight[window, :, :, None, :] @ hidden.transpose(-1, -2))[..., 0, :]
            logits = logits.add_(query_bias[window, ..., None])
            weights[window] = logits.mul_(scale).masked_fill_(~mask[0], float("-inf")).softmax(dim=-1)
            pooled[window] = (weights[window][..., None, :] @ hidden)[..., 0, :]
        ctx.save_for_backward(source, target, step, query_weight, weights, mask)
        ctx.scale = scale
        return weights, pooled

    @staticmethod
    def backward(ctx, grad_weights, grad_pooled):  # noqa: ANN001, ANN205
        source, target, step, query_weight, weights, mask = ctx.saved_tensors
        grad_source, grad_target = torch.zeros_like(source), torch.zeros_like(target)
        grad_step = torch.zeros_like(step[0])
        grad_query_weight = torch.empty_like(query_weight)
        grad_query_bias = query_weight.new_empty(query_weight.shape[:3])
        for window in range(target.shape[0]):
            hidden = torch.add(source[window], target[window]).add_(step[0]).relu_()  # (L_j, 25, L_i, d)
            weight = weights[window]
            grad_weight = (grad_pooled[window, :, :, None, :] @ hidden.transpose(-1, -2))[..., 0, :]
            if grad_weights is not None:
                grad_weight += grad_weights[window]
            # softmax backward (masked sources have weight 0), then through the scale
            grad_logits = weight * (grad_weight - (weight * grad_weight).sum(-1, keepdim=True)) * ctx.scale
            grad_query_bias[window] = grad_logits.sum(-1)
            grad_query_weight[window] = (grad_logits[..., None, :] @ hidden)[..., 0, :]
            grad_hidden = weight[..., None] * grad_pooled[window][:, :, None, :]
            grad_hidden.addcmul_(grad_logits[..., None], query_weight[window][:, :, None, :])
            # ReLU's backward as autograd takes it: one pass, no (hidden > 0) mask to convert and multiply
            grad_hidden = torch.ops.aten.threshold_backward(grad_hidden, hidden, 0.0)
            grad_source[window] = grad_hidden.sum(0)
            grad_target[window] = grad_hidden.sum(2, keepdim=True)
            grad_step += grad_hidden.sum(1, keepdim=True)
        return grad_source, grad_target, grad_step[None], grad_query_weight, grad_query_bias, None, None


class PoseOptimizer(nn.Module):
    """KPO (Sec. 3.4): candidates of every joint (and the translation) in frame t_j from the other
    frames t_i by integrating predicted velocities (Eq. 10), weighed by attention against the frame's
    own prediction and feature; the refined position is the attention-weighted candidate mean plus a
    small learned correction."""

    fused = True  # in training, the candidate scoring by ``_CandidateAttention``; False: autograd over the formula

    def __init__(self, config: ModelConfig):
        super().__init__()
        d = config.attention_dim
        self.mode, self.window = config.optimizer, config.kpo_window
        self.query = nn.Linear(3 + config.feature_dim, d)
        self.token = nn.Parameter(torch.zeros(N_JOINTS + 1, d))
        self.candidate = mlp([4, d, d])
        self.correction = mlp([2 * d, d, 3])
        nn.init.normal_(self.token, std=0.02)
        nn.init.zeros_(self.correction[-1].weight)
        nn.init.zeros_(self.correction[-1].bias)

    def candidate_mask(self, length: int, device) -> torch.Tensor:
        """(L_j, L_i) bool: which source frames t_i give candidates for frame t_j (t_j itself always)."""
        target = torch.arange(length, device=device)[:, None]
        source = torch.arange(length, device=device)[None, :]
        if self.mode == "short":
            mask = source == target - 1
        elif self.mode == "long":
            mask = source == 0
        else:
            mask = (source - target).abs() <= self.window
        return mask | (source == target)

    def forward(self, positions: torch.Tensor, velocities: torch.Tensor, feature: torch.Tensor,
                ref: torch.Tensor) -> torch.Tensor:  # fmt: skip
        """positions (B, L, 25 or 24, 3) global; velocities (same shape) per frame -> refined (same shape)."""
        batch, length, tokens, _ = positions.shape
        # P(t) = sum_{s < t} K(s): the candidate from t_i for t_j is X(t_i) + P(t_j) - P(t_i)
        integrated = torch.cat([torch.zeros_like(velocities[:, :1]), velocities[:, :-1].cumsum(1)], dim=1)
        start = (positions - integrated).transpose(1, 2)  # X(t_i) - P(t_i), (B, 25, L_i, 3)
        # The candidate MLP's first layer is linear in [candidate - own, (t_i - t_j) / L], so it splits
        # into a per-source, a per-target and a per-step term: the same keys without materialising
        # the (B, L_j, 25, L_i, 4) candidate inputs (layout (B, L_j, 25, L_i, .) keeps the matmuls copy-free).
        # The second layer is linear too: keys = relu(h) @ W2^T + b2, so the logits are relu(h) . (W2^T q)
        # + b2 . q and, the weights summing to 1, the context W2 (sum_i w_i relu(h_i)) + b2: no
        # (B, L_j, 25, L_i, d) x (d, d) matmul (the same numbers up to rounding).
        first, second = self.candidate[0], self.candidate[2]
        w_position, w_step = first.weight[:, :3], first.weight[:, 3]
        offsets = torch.arange(length, device=positions.device, dtype=positions.dtype)
        steps = (offsets[None, :] - offsets[:, None]) / length  # (L_j, L_i)
        source = (start @ w_position.T)[:, None]  # (B, 1, 25, L_i, d)
        target = ((integrated - positions) @ w_position.T + first.bias)[:, :, :, None]  # (B, L_j, 25, 1, d)
        step = (steps[..., None] * w_step)[None, :, None]  # (1, L_j, 1, L_i, d)
        query = self.query(torch.cat([positions - ref[:, :, None], feature[:, :, None].expand(-1, -1, tokens, -1)], -1))
        query = query + self.token[:tokens]  # (B, L_j, 25, d)
        scale = second.weight.shape[0] ** -0.5
        query_weight, query_bias = query @ second.weight, query @ second.bias
        mask = self.candidate_mask(length, positions.device)[None, :, None, :]
        if self.fused and torch.is_grad_enabled():  # without a gradient the formula is as fast (bench/kpo.py)
            weights, pooled = _CandidateAttention.apply(source, target, step, query_weight, query_bias, mask, scale)
        else:
            hidden = torch.add(source, target).add_(step).relu_()
            logits = (hidden @ query_weight[..., None])[..., 0] + query_bias[..., None]
            weights = (logits * scale).masked_fill(~mask, float("-inf")).softmax(dim=-1)
            pooled = (weights[..., None, :] @ hidden)[..., 0, :]
        # the weights sum to 1: sum_i w_i (start_i + P(t_j)) = sum_i w_i start_i + P(t_j)
        combined = (weights[..., None, :] @ start[:, None])[..., 0, :] + integrated
        context = second(pooled)
        return combined + self.correction(torch.cat([query, context], dim=-1))


@register("livehps++")
class LiveHPSPlusPlus(BodyModelHead):
    """The full network; ``forward`` gives every intermediate that a loss or a metric needs."""

    partial_forward = True  # forward(..., until=...) (see forward)
    output_frames = True  # forward(..., only_frames=...) (see forward)
    trainable = ("guidance", "tracker", "velocity", "optimizer", "translation", "rotation", "shape")
    solver_modules = ("rotation", "shape")  # they read only ``solver_inputs`` (a stage may cache those)

    def __init__(self, config: ModelConfig, body: BodyModel | None = None):
        super().__init__()
        self.config = config
        self.body = body or BodyModel()
        use_trajectory = config.normalisation == "trajectory"
        self.tracker = BodyTracker(config, use_trajectory)
        self.guidance = BodyTracker(config, use_trajectory) if config.use_guidance else None
        if config.optimizer != "none":
            self.velocity = VelocityPredictor(config, self.tracker.points.point_dim)
            self.optimizer = PoseOptimizer(config)
        else:
            self.velocity = self.optimizer = None
        if config.translation == "lip":
            self.translation = mlp([config.feature_dim, config.feature_dim // 4, 3])
        elif config.translation == "livehps":
            self.translation = TranslationAttention(config)
        else:
            self.translation = None
        self.rotation = SolverBlock(config, 6, pooled=False)
        self.shape = SolverBlock(config, self.body.n_betas, pooled=True)

    def network_inputs(
        self, points: torch.Tensor, loc: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """(network points, ref origin (B, L, 3), trajectory or None) for the configured normalisation."""
        trajectory = trajectory_of(loc, time_axis=1)
        if self.config.normalisation == "sequence":
            return points + trajectory[:, :, None], loc[:, :1].expand_as(loc), None
        return points, loc, trajectory if self.config.normalisation == "trajectory" else None

    def track(self, points: torch.Tensor, loc: torch.Tensor) -> dict[str, torch.Tensor]:
        """The learning network alone: its feature and global joints / translation."""
        network_points, ref, trajectory = self.network_inputs(points, loc)
        tracked = self.tracker(network_points, trajectory)
        tracked["ref"] = ref
        tracked["network_points"] = network_points
        return tracked

    def guide(
        self, human_points: torch.Tensor, human_loc: torch.Tensor, gt_translation: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """The guidance network on GT-sampled human points and the GT trajectory (training only)."""
        if self.guidance is None:
            raise RuntimeError("this model was built without a guidance network (use_guidance: false)")
        points, human_loc, to_world = self.to_model_frame(human_points, human_loc)
        if to_world is not None:
            gt_translation = frames.rotate_points(gt_translation, to_world.transpose(1, 2))
        trajectory = trajectory_of(gt_translation, time_axis=1) if self.config.normalisation == "trajectory" else None
        if self.config.normalisation == "sequence":
            points = points + (human_loc - human_loc[:, :1])[:, :, None]
        guided = self.guidance(points, trajectory)
        if to_world is not None:  # joints and offset are vectors relative to the frame's centre
            guided["joints"] = frames.rotate_points(guided["joints"], to_world)
            guided["offset"] = frames.rotate_points(guided["offset"], to_world)
        return guided

    def forward(
        self, points: torch.Tensor, loc: torch.Tensor, vertex_ids: torch.Tensor | None = None, until: str = "smpl",
        solver_inputs: dict[str, torch.Tensor] | None = None, only_frames: slice | None = None,
    ) -> ModelOutput:  # fmt: skip
        """points (B, L, 256, 3) centred per frame, loc (B, L, 3) -> all outputs (global, metres);
        ``vertex_ids`` limits the output vertices to a subset (a cheaper vertex loss); ``until``
        (``tbt``, ``kpo``, ``smpl``) stops after that module: a training stage runs what its losses need.
        ``solver_inputs``: this batch's ``solver_inputs(points, loc)`` computed before (a stage
        that trains the solver alone caches them): only the solver and the body model run.
        ``only_frames``: the solver's per-frame outputs and the body model for those frames only (the
        newest, in streaming); the modules before it still run on the whole window."""
        if solver_inputs is not None:
            out = {key: value for key, value in solver_inputs.items() if key != "to_world"}
            to_world = solver_inputs.get("to_world")
            out.update(self.solve(out["joints_kpo"], out["translation_kpo"], out["feature"], vertex_ids, only_frames,
                                  to_world))  # fmt: skip
        else:
            points, loc, to_world = self.to_model_frame(points, loc)
            out = self.forward_in_frame(points, loc, vertex_ids, until, only_frames, to_world)
        return out if to_world is None else frames.outputs_to_world(out, to_world, posed_in_world=True)

    def solver_inputs(self, points: torch.Tensor, loc: torch.Tensor) -> dict[str, torch.Tensor]:
        """What the SMPL solver reads, in the model's frame: ``feature`` (B, L, F), ``joints_kpo``
        (B, L, 24, 3), ``translation_kpo`` (B, L, 3), and ``to_world`` (B, 3, 3) for the sensor frame."""
        points, loc, to_world = self.to_model_frame(points, loc)
        out = self.forward_in_frame(points, loc, None, "kpo")
        inputs = {key: out[key] for key in ("feature", "joints_kpo", "translation_kpo")}
        return inputs if to_world is None else inputs | {"to_world": to_world}

    def forward_in_frame(self, points: torch.Tensor, loc: torch.Tensor, vertex_ids: torch.Tensor | None,
                         until: str, only_frames: slice | None = None,
                         to_world: torch.Tensor | None = None) -> dict[str, torch.Tensor]:  # fmt: skip
        """``forward`` in the model's own frame (``to_model_frame``); the body posed in the world
        with ``to_world`` (``pose_body``)."""
        tracked = self.track(points, loc)
        ref, feature = tracked["ref"], tracked["feature"]
        joints = tracked["joints"] + ref[:, :, None]
        translation = ref - tracked["offset"]  # T_hat = ref - T
        out = {
            "feature": feature,
            "joints_tbt": joints,
            "translation_tbt": translation,
            "offset_tbt": tracked["offset"],
        }
        if until == "tbt":
            return out
        refine_translation = self.config.translation == "kpo"
        if self.optimizer is not None:
            positions = torch.cat([joints, translation[:, :, None]], dim=2) if refine_translation else joints
            velocities = self.velocity(
                positions - ref[:, :, None], feature, tracked["network_points"], tracked["point_features"]
            )
            refined = self.optimizer(positions, velocities, feature, ref)
            out["velocity"] = velocities[:, :, :N_JOINTS]
            joints = refined[:, :, :N_JOINTS]
            if refine_translation:
                out["velocity_translation"] = velocities[:, :, N_JOINTS]
                translation = refined[:, :, N_JOINTS]
        if not refine_translation:
            translation = self.estimate_translation(points, loc, joints, tracked)
        out.update(joints_kpo=joints, translation_kpo=translation, offset_kpo=translation_offset(loc, translation))
        if until == "kpo":
            return out
        out.update(self.solve(joints, translation, feature, vertex_ids, only_frames, to_world))
        return out

    def estimate_translation(self, points: torch.Tensor, loc: torch.Tensor, joints: torch.Tensor,
                             tracked: dict[str, torch.Tensor]) -> torch.Tensor:  # fmt: skip
        """A Table-2 translation estimator in place of ours (``config.translation``) -> T (B, L, 3)."""
        if self.config.translation == "average":
            return loc
        if self.config.translation == "lip":
            return loc - self.translation(tracked["temporal_feature"])
        return loc - self.translation(joints - loc[:, :, None], points, tracked["feature"])

    def solve(self, joints: torch.Tensor, translation: torch.Tensor, feature: torch.Tensor,
              vertex_ids: torch.Tensor | None = None, only_frames: slice | None = None,
              to_world: torch.Tensor | None = None) -> dict[str, torch.Tensor]:  # fmt: skip
        """SMPL solver + body model: 24 x 6D rotations and one beta per window from the refined joints
        (rotations and the posed body for ``only_frames``, when given; posed in the world with
        ``to_world``, ``pose_body``)."""
        local, torso = self.solver_joints(joints)
        if only_frames is not None:
            torso = torso[:, only_frames] if torso is not None else None
            translation = translation[:, only_frames]
        rot6d = self.root_from_torso(self.rotation(local, feature, only_frames), torso)
        return self.pose_body(rot6d, self.shape(local, feature), translation, vertex_ids, to_world)
