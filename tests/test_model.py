import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from livehps.body import BodyModel, load_body_model_data
from livehps.config import from_dict
from livehps.lidar.sensor import load_sensor
from livehps.models import available_models, build_model
from livehps.models.config import ModelConfig
from livehps.motion.procedural import locomotion
from livehps.scene.config import SynthConfig
from livehps.synth.compose import generate_sequence
from livehps.synth.storage import merge_split, part_path, write_part
from livehps.train.config import Stage
from livehps.train.data import window_tensors
from livehps.train.loop import (
    CheckpointError,
    load_checkpoint,
    model_config,
    model_from_checkpoint,
    save_model,
    set_trainable,
    step_losses,
)
from livehps.train.losses import LossWeights

ALL_LOSSES = Stage("all", 1, ["guidance", "distill", "tbt", "nvp", "kpo", "smpl"],
                   ["guidance", "tracker", "velocity", "optimizer", "rotation", "shape"])  # fmt: skip
KEYS = ("points", "loc", "human_points", "n_human", "valid", "poses", "betas", "joints", "trans")


@pytest.fixture(scope="module")
def body32() -> BodyModel:
    return BodyModel()


@pytest.fixture(scope="module")
def sequences(body32):
    config = from_dict(SynthConfig, {"frames_per_sequence": 16, "distance_m": [6.0, 8.0],
                                     "static": {"count": [0, 1]}, "dynamic": {"count": [0, 0]}})  # fmt: skip
    clips = [locomotion(0, body32, seconds=4)]
    return [generate_sequence(config, load_sensor("os1-128"), body32, clips, (0, 0, i)) for i in range(2)]


def windows(sequences, length: int, starts=(0,)) -> dict[str, torch.Tensor]:
    items = [
        window_tensors({k: s[k][a : a + length] for k in KEYS} | {"fps": s["fps"]}) for s in sequences for a in starts
    ]
    return {key: torch.stack([item[key] for item in items]) for key in items[0]}


def small(**changes) -> ModelConfig:
    return dataclasses.replace(model_config("small"), **changes)


def test_registry_and_module_shapes(body32, sequences):
    assert "livehps++" in available_models()
    with pytest.raises(ValueError, match="unknown model"):
        build_model("livehps+++", small())
    model = build_model("livehps++", small(), body=body32)
    batch = windows(sequences, 8)
    out = model(batch["points"], batch["loc"])
    b, length = 2, 8
    expected = {"feature": (b, length, 128), "joints_tbt": (b, length, 24, 3), "translation_tbt": (b, length, 3),
                "velocity": (b, length, 24, 3), "velocity_translation": (b, length, 3),
                "joints_kpo": (b, length, 24, 3),
                "translation_kpo": (b, length, 3), "rot6d": (b, length, 24, 6), "betas": (b, 10),
                "smpl_joints": (b, length, 24, 3), "vertices": (b, length, body32.n_vertices, 3)}  # fmt: skip
    for key, shape in expected.items():
        assert tuple(out[key].shape) == shape, key
    guided = model.guide(batch["human_points"], batch["human_loc"], batch["translation"])
    assert guided["feature"].shape == (b, length, 128) and guided["joints"].shape == (b, length, 24, 3)
    # the SMPL output puts the pelvis where the refined translation says
    assert torch.allclose(out["smpl_joints"][:, :, 0], out["translation_kpo"], atol=1e-4)
    inferred = model.eval().infer(batch["points"], batch["loc"])
    assert inferred["pose_axis_angle"].shape == (b, length, 24, 3) and inferred["trans"].shape == (b, length, 3)
    # a training stage's partial forward: the same numbers, and nothing past the module it stops at
    with torch.no_grad():
        whole = model(batch["points"], batch["loc"])
        for until, last in (("tbt", "offset_tbt"), ("kpo", "translation_kpo")):
            part = model(batch["points"], batch["loc"], until=until)
            assert last in part and "rot6d" not in part and torch.equal(part[last], whole[last])
        assert "velocity" not in model(batch["points"], batch["loc"], until="tbt")


def test_paper_config_builds_and_runs(body32):
    model = build_model("livehps++", model_config("paper"), body=body32).eval()
    assert model.tracker.points.input_transform is not None and model.config.feature_dim == 1024
    out = model.infer(torch.randn(1, 4, 256, 3) * 0.3, torch.randn(1, 4, 3))
    assert out["joints"].shape == (1, 4, 24, 3) and torch.isfinite(out["vertices"]).all()


def grads(model, batch, stage: Stage) -> dict[str, bool]:
    set_trainable(model, stage.train)
    model.zero_grad()
    sum(step_losses(model, batch, stage, LossWeights()).values()).backward()
    return {name: any(p.grad is not None and p.grad.abs().sum() > 0 for p in getattr(model, name).parameters())
            for name in ("tracker", "velocity", "optimizer", "rotation", "shape")
            if getattr(model, name) is not None}  # fmt: skip


def test_ablation_switches_change_the_computation(body32, sequences):
    batch = windows(sequences, 8)
    torch.manual_seed(0)
    full = build_model("livehps++", small(), body=body32)
    flowing = grads(full, batch, ALL_LOSSES)
    assert all(flowing.values()), flowing
    # without NVP & KPO: no such modules, no velocity outputs, the solver sees the tracker's joints
    torch.manual_seed(0)
    plain = build_model("livehps++", small(optimizer="none"), body=body32)
    assert plain.velocity is None and plain.optimizer is None
    out = plain(batch["points"], batch["loc"])
    assert "velocity" not in out and torch.equal(out["joints_kpo"], out["joints_tbt"])
    # a stage that trains the tracker only gives the KPO no gradient
    tracker_only = Stage("tbt", 1, ["tbt"], ["tracker"])
    assert grads(full, batch, tracker_only) == {"tracker": True, "velocity": False, "optimizer": False,
                                                 "rotation": False, "shape": False}  # fmt: skip
    # optimizer variants: different candidate sets, different refined joints from the same weights
    masks = {}
    for mode in ("kpo", "short", "long"):
        model = build_model("livehps++", small(optimizer=mode), body=body32)
        masks[mode] = model.optimizer.candidate_mask(8, "cpu")
    assert (
        masks["kpo"].all()
        and masks["short"].sum() == 8 + 7
        and masks["long"][:, 0].all()
        and masks["long"].sum() == 8 + 7
    )
    windowed = build_model("livehps++", small(kpo_window=1), body=body32).optimizer.candidate_mask(8, "cpu")
    assert windowed.sum() == 8 + 2 * 7
    state = full.state_dict()
    short = build_model("livehps++", small(optimizer="short"), body=body32)
    short.load_state_dict(state)
    full.eval(), short.eval()
    with torch.no_grad():
        a, b = full(batch["points"], batch["loc"]), short(batch["points"], batch["loc"])
    assert torch.equal(a["joints_tbt"], b["joints_tbt"]) and not torch.allclose(a["joints_kpo"], b["joints_kpo"])
    # normalisation variants: the trajectory branch exists only for TBT; sequence-wise shifts the input
    frame = build_model("livehps++", small(normalisation="frame"), body=body32)
    assert frame.tracker.fusion is None and full.tracker.fusion is not None
    sequence = build_model("livehps++", small(normalisation="sequence"), body=body32)
    points, ref, trajectory = sequence.network_inputs(batch["points"], batch["loc"])
    assert trajectory is None and torch.equal(ref, batch["loc"][:, :1].expand_as(batch["loc"]))
    shift = (batch["loc"] - batch["loc"][:, :1])[:, :, None].expand_as(points)
    assert torch.allclose(points - batch["points"], shift, atol=1e-6)  # float32 round-off of (p + t) - p
    with pytest.raises(ValueError, match="optimizer"):
        small(optimizer="medium")


def test_kpo_matches_explicit_candidates(body32):
    """The factorised KPO equals Eq. 10 written out: every candidate X(t_i) + P(t_j) - P(t_i)
    materialised, embedded and attended to; and exact velocities give exact candidates."""
    torch.manual_seed(0)
    kpo = build_model("livehps++", small(kpo_window=3), body=body32).optimizer
    positions, velocities = torch.randn(2, 6, 25, 3), 0.1 * torch.randn(2, 6, 25, 3)
    feature, ref = torch.randn(2, 6, 128), torch.randn(2, 6, 3)
    integrated = torch.cat([torch.zeros_like(velocities[:, :1]), velocities[:, :-1].cumsum(1)], 1)
    candidates = torch.stack([torch.stack([positions[:, i] + integrated[:, j] - integrated[:, i] for i in range(6)], 1)
                              for j in range(6)], 1)  # (B, L_j, L_i, 25, 3)  # fmt: skip
    steps = torch.tensor([[(i - j) / 6 for i in range(6)] for j in range(6)])[None, :, :, None, None]
    keys = kpo.candidate(torch.cat([candidates - positions[:, :, None], steps.expand(2, 6, 6, 25, 1)], -1))
    query = kpo.query(torch.cat([positions - ref[:, :, None], feature[:, :, None].expand(-1, -1, 25, -1)], -1))
    query = query + kpo.token
    logits = torch.einsum("bjnd,bjind->bjin", query, keys) / keys.shape[-1] ** 0.5
    mask = kpo.candidate_mask(6, "cpu")[None, :, :, None]
    weights = logits.masked_fill(~mask, float("-inf")).softmax(2)
    expected = torch.einsum("bjin,bjinc->bjnc", weights, candidates) + kpo.correction(
        torch.cat([query, torch.einsum("bjin,bjind->bjnd", weights, keys)], -1)
    )
    assert torch.allclose(kpo(positions, velocities, feature, ref), expected, atol=1e-5)
    # exact velocities of a trajectory: every candidate is the true position, so is their mean
    path = torch.randn(2, 1, 25, 3) + 0.05 * torch.arange(6.0)[None, :, None, None] ** 2
    exact = torch.cat([path[:, 1:] - path[:, :-1], torch.zeros_like(path[:, :1])], 1)
    assert torch.allclose(kpo(path, exact, feature, ref), path, atol=1e-5)  # the correction starts at zero


def test_inference_shortcuts_match_the_training_computation(body32):
    """Eval-mode PointNet (BatchNorm folded into its Linear, max-pool by amax) and the solver's
    per-frame share of ``spatial_in`` give the numbers of the modules as written."""
    from livehps.models import layers
    from livehps.models.layers import PointNet

    torch.manual_seed(0)
    net = PointNet((16, 32), 48, input_transforms=True)
    with torch.no_grad():  # non-trivial running statistics, as after training
        for module in net.modules():
            if isinstance(module, torch.nn.BatchNorm1d):
                module.running_mean.normal_()
                module.running_var.uniform_(0.5, 2.0)
                module.weight.normal_()
                module.bias.normal_()
    points = torch.randn(3, 40, 3)
    net.eval()
    per_point, pooled = net(points)

    def reference(points):  # the Sequential modules called as they are, max with indices
        x = torch.bmm(points, net.input_transform.head(net.input_transform.features(points.reshape(-1, 3))
                      .view(3, 40, -1).max(1).values).view(-1, 3, 3) + torch.eye(3))  # fmt: skip
        for index, layer in enumerate(net.point_layers):
            x = layer(x.reshape(-1, x.shape[-1])).view(3, 40, -1)
            if index == 0:
                tnet = net.feature_transform
                x = torch.bmm(x, tnet.head(tnet.features(x.reshape(-1, 16)).view(3, 40, -1).max(1).values)
                              .view(-1, 16, 16) + torch.eye(16))  # fmt: skip
        return x, net.global_layer(x.reshape(-1, 32)).view(3, 40, -1).max(1).values

    with torch.no_grad():
        expected_points, expected_pooled = reference(points)
        assert torch.allclose(per_point, expected_points, atol=1e-4)
        assert torch.allclose(pooled, expected_pooled, atol=1e-4)
        # without a gradient each Linear (+ ReLU) runs as oneDNN's fused linear (layers.linear)
        assert layers.FUSED_LINEAR  # the pinned CPU build has it
        fused_points, fused_pooled = net(points)
        assert torch.allclose(fused_points, expected_points, atol=1e-4)
        assert torch.allclose(fused_pooled, expected_pooled, atol=1e-4)
    assert net(points)[1].grad_fn is not None  # the gradient path still runs (max, not the folded rows)
    block = build_model("livehps++", small(), body=body32).rotation
    embed, feature_dim = small().joint_embed, small().feature_dim
    per_joint, joints, feature = torch.randn(2, 5, 24, embed), torch.randn(2, 5, 24, 3), torch.randn(2, 5, feature_dim)
    expected = block.spatial_in(torch.cat([per_joint, joints, feature[:, :, None].expand(-1, -1, 24, -1)], -1))
    assert torch.allclose(block.spatial_tokens(per_joint, joints, feature), expected, atol=1e-5)


def test_pooled_batch_norm_equals_batch_norm_then_max_in_training():
    """The PointNet's frame feature in training (``layers.pooled_pointwise``: max of the Linear's
    output, then BatchNorm's affine map) gives BatchNorm-then-max's output, gradients and running
    statistics, channels with a negative BatchNorm scale included (their min is taken)."""
    import copy

    from livehps.models.layers import apply_pointwise, batch_statistics, max_pool, pointwise, pooled_pointwise

    torch.manual_seed(0)
    layer = pointwise(6, 5, activation=False).double()
    with torch.no_grad():
        layer[1].weight.copy_(torch.tensor([1.0, -0.5, 2.0, -1.5, 0.3]))
        layer[1].bias.normal_()
    reference = copy.deepcopy(layer)
    points = torch.randn(4, 7, 6, dtype=torch.float64, requires_grad=True)
    points_reference = points.detach().clone().requires_grad_()
    upstream = torch.randn(4, 5, dtype=torch.float64)
    for _ in range(2):  # the second step starts from the first's running statistics
        ours, theirs = pooled_pointwise(layer, points), max_pool(apply_pointwise(reference, points_reference))
        assert torch.allclose(ours, theirs, atol=1e-12)
        (ours * upstream).sum().backward()
        (theirs * upstream).sum().backward()
    assert torch.allclose(points.grad, points_reference.grad, atol=1e-12)
    for name, parameter in layer.named_parameters():
        assert torch.allclose(parameter.grad, dict(reference.named_parameters())[name].grad, atol=1e-12), name
    for name, buffer in layer.named_buffers():
        assert torch.equal(buffer, dict(reference.named_buffers())[name]) if buffer.dtype == torch.long \
            else torch.allclose(buffer, dict(reference.named_buffers())[name], atol=1e-12), name  # fmt: skip
    rows = torch.randn(1000, 3) * 2 + 5  # the CPU statistics kernel returns the mean and the biased variance
    mean, var = batch_statistics(rows)
    assert torch.allclose(mean, rows.mean(0), atol=1e-5) and torch.allclose(var, rows.var(0, unbiased=False), atol=1e-4)


def tiled_frames(n_frames: int, n_points: int, channels: int = 3, seed: int = 0) -> torch.Tensor:
    """(n_frames, n_points, channels) float64 frames of 1..7 distinct points each, tiled as the
    preprocessing tiles a frame with fewer points than the network reads."""
    generator = torch.Generator().manual_seed(seed)
    points = torch.randn(n_frames, n_points, channels, dtype=torch.float64, generator=generator)
    counts = torch.arange(n_frames) % 7 + 1
    order = torch.arange(n_points) % counts[:, None]
    return torch.gather(points, 1, order[..., None].expand(-1, -1, channels))


@pytest.mark.parametrize("dtype,channels", [(torch.float32, 3), (torch.float32, 5), (torch.float64, 3),
                                            (torch.float16, 3), (torch.float32, 9)])  # fmt: skip
def test_distinct_points_packs_each_frames_distinct_points_once(dtype, channels):
    """``distinct_points``: one packed row per distinct point of each frame (equal in every
    channel), every point mapped to a row of its own frame holding its coordinates, copies counted;
    by the mixed 64-bit key (float32, float64, up to 8 channels) and by the lexsort (the rest)."""
    from livehps.models.layers import distinct_points

    points = tiled_frames(9, 20, channels=channels).to(dtype)
    points[3, 5] = torch.nextafter(points[3, 6], torch.tensor(float("inf"), dtype=dtype))  # one ulp apart
    points[4, 0], points[4, 1] = 0.0, -0.0  # equal as numbers; by the key (its bits) kept apart
    by_bits = dtype in (torch.float32, torch.float64) and channels <= 8
    distinct = distinct_points(points)
    expected = sum(len(torch.unique(frame, dim=0)) for frame in points) + by_bits
    assert len(distinct.index) == len(distinct.counts) == len(distinct.frame) == expected
    flat = points.reshape(-1, channels)
    copies = flat[distinct.index][distinct.inverse]  # every point is its row's copy (bit for bit by the key)
    assert torch.equal(copies.view(torch.uint8), flat.view(torch.uint8)) if by_bits else torch.equal(copies, flat)
    assert torch.equal(distinct.frame[distinct.inverse], torch.arange(9).repeat_interleave(20))
    assert float(distinct.counts.sum()) == 9 * 20
    assert torch.equal(torch.bincount(distinct.inverse).to(dtype), distinct.counts)


@pytest.mark.parametrize("training,transforms,colliding", [(True, False, False), (False, False, False),
                                                            (True, True, False), (True, False, True)])  # fmt: skip
def test_pointnet_on_distinct_points_equals_every_point(training, transforms, colliding, monkeypatch):
    """``PointNet.forward_distinct`` (each frame's per-point layers once per distinct point, the
    batch statistics weighted by the copies) gives what the PointNet gives on every point: per-point
    and pooled features, every parameter's gradient, the running statistics, in training and eval
    mode (the running statistics, gradients through them), channels with a negative BatchNorm scale
    included (their min is pooled), with the paper's learned input and feature transforms too; and
    with every sort key equal (``colliding``: copies that another point separates get rows of
    their own), which only packs fewer."""
    import copy

    from livehps.models import layers

    if colliding:  # the frames' copies are interleaved (0, 1, 2, 0, 1, 2, ...): each gets its own row
        true_rows = len(layers.distinct_points(tiled_frames(10, 24)).index)
        monkeypatch.setattr(layers, "_KEY_MULTIPLIERS", (0,) * 8)
        assert len(layers.distinct_points(tiled_frames(10, 24)).index) > 2 * true_rows
    torch.manual_seed(0)
    net = layers.PointNet((8, 16), 12, input_transforms=transforms).double().train(training)
    with torch.no_grad():
        for transform in (net.input_transform, net.feature_transform) if transforms else ():
            transform.head[-1].weight.normal_(std=0.1)  # not the identity
        net.global_layer[1].weight.mul_(torch.where(torch.arange(12) % 3 == 0, -1.0, 1.0).double())
        for norm in [layer[1] for layer in net.point_layers] + [net.global_layer[1]]:
            norm.running_mean.normal_()
            norm.running_var.uniform_(0.5, 2.0)
    points = tiled_frames(10, 24)
    monkeypatch.setattr(layers, "PACK_MIN_ROWS", 0)  # pack however few the points
    results = {}
    for pack in (True, False):
        model = copy.deepcopy(net)
        monkeypatch.setattr(layers, "PACK_DISTINCT", pack)
        for step in range(2):  # the second step starts from the first's running statistics
            features, pooled = model(points + step)
            ((features.sin() * 1.3).sum() + (pooled.cos() * torch.arange(12)).sum()).backward()
        results[pack] = (features, pooled, {k: p.grad for k, p in model.named_parameters()}, model.state_dict())
    (features, pooled, grads, state), (features_0, pooled_0, grads_0, state_0) = results[True], results[False]
    assert torch.allclose(features, features_0, atol=1e-12) and torch.allclose(pooled, pooled_0, atol=1e-12)
    for name, grad in grads.items():  # a Linear's bias before BatchNorm: zero up to rounding in both
        assert torch.allclose(grad, grads_0[name], atol=1e-9), name
    for name, value in state.items():
        assert torch.allclose(value.double(), state_0[name].double(), atol=1e-12), name


def test_counted_statistics_hold_in_float32_far_from_zero():
    """The packed rows' batch statistics in float32 match BatchNorm's own kernel on the unpacked
    rows where the mean is 3,000 spreads from zero (E[z^2] - mean^2 would lose the variance)."""
    from livehps.models.layers import counted_statistics

    generator = torch.Generator().manual_seed(0)
    rows = torch.randn(4000, 6, generator=generator) * 0.01 + 30.0
    counts = torch.randint(1, 5, (4000,), generator=generator).float()
    mean, var = counted_statistics(rows, counts)
    unpacked = rows.repeat_interleave(counts.long(), 0)
    reference_mean, reference_var = torch.batch_norm_update_stats(unpacked, None, None, 0.0)
    assert torch.allclose(mean, reference_mean, atol=1e-4) and torch.allclose(var, reference_var, rtol=1e-3)


def test_pooled_layer_from_the_rows_covariance_holds_in_float32(monkeypatch):
    """The PointNet's pooled layer in training from the rows' covariance (``POOLED_FROM_COVARIANCE``)
    against the Linear's output and ``_CountedPooledBatchNorm`` in float64: pooled features, the
    running statistics and every gradient, in float32, with rows 30 spreads from zero, channels of
    either BatchNorm sign and one whose weight lies along the rows' smallest spread."""
    import copy
    import dataclasses

    from livehps.models import layers

    generator = torch.Generator().manual_seed(3)
    frames = (tiled_frames(40, 64, channels=6, seed=1) * 0.5 + 15.0).float()  # every channel far from zero
    distinct = layers.distinct_points(frames)
    rows = frames.reshape(-1, 6).index_select(0, distinct.index)
    layer = layers.pointwise(6, 10, activation=False).train()
    with torch.no_grad():
        layer[1].weight.copy_(torch.randn(10, generator=generator))  # negative scales pool the min
        layer[0].weight[0] = torch.linalg.svd(rows - rows.mean(0)).Vh[-1] * 2.0  # the thinnest direction
    results = {}
    for covariance, dtype in ((True, torch.float32), (False, torch.float64)):
        model, inputs = copy.deepcopy(layer).to(dtype), rows.clone().to(dtype).requires_grad_()
        monkeypatch.setattr(layers, "POOLED_FROM_COVARIANCE", covariance)
        pooled = layers.counted_pooled(model, inputs, dataclasses.replace(distinct, counts=distinct.counts.to(dtype)))
        (pooled.sin() * torch.arange(10, dtype=dtype)).sum().backward()
        results[covariance] = (pooled, inputs.grad, {k: p.grad for k, p in model.named_parameters()},
                               model.state_dict())  # fmt: skip
    (pooled, grad, grads, state), (pooled_0, grad_0, grads_0, state_0) = results[True], results[False]

    def close(ours: torch.Tensor, theirs: torch.Tensor, what: str, rtol: float = 1e-4) -> None:
        error = float((ours.detach().double() - theirs.detach()).abs().max())
        assert error <= rtol * max(float(theirs.detach().abs().max()), 1e-3), (what, error)

    close(pooled, pooled_0, "pooled")
    close(grad, grad_0, "rows' gradient")
    for name in ("0.weight", "1.weight", "1.bias"):
        close(grads[name], grads_0[name], name)
    for name in ("1.running_mean", "1.running_var"):
        close(state[name], state_0[name], name)


def test_pointnet_packs_only_batches_of_enough_points(monkeypatch):
    """Under ``PACK_MIN_ROWS`` points (a streamed window) the PointNet runs on every point, at or
    over it on the distinct ones (``forward_distinct``), and never where the points need a gradient."""
    from livehps.models import layers

    net = layers.PointNet((8, 16), 12).eval()
    calls = []
    forward_distinct = net.forward_distinct
    monkeypatch.setattr(net, "forward_distinct", lambda points: calls.append(len(points)) or forward_distinct(points))
    monkeypatch.setattr(layers, "PACK_MIN_ROWS", 10 * 24)
    net(tiled_frames(9, 24).float())
    assert calls == []
    net(tiled_frames(10, 24).float())
    assert calls == [10]
    net(tiled_frames(10, 24).float().requires_grad_())
    assert calls == [10]


def test_the_network_on_packed_points_computes_what_it_computes_on_every_point(body32, monkeypatch):
    """LiveHPS++ with its PointNets packed (tracker, guidance, the NVP's keys from packed rows)
    gives the same outputs and parameter gradients as on every point, on tiled frames."""
    import copy

    from livehps.models import layers

    torch.manual_seed(0)
    model = build_model("livehps++", small(), body=copy.deepcopy(body32)).double().train()  # the fixture stays float32
    points = tiled_frames(2 * 6, 32).view(2, 6, 32, 3) * 0.3
    loc = torch.randn(2, 6, 3, dtype=torch.float64)
    monkeypatch.setattr(layers, "PACK_MIN_ROWS", 0)  # pack however few the points
    results = {}
    for pack in (True, False):
        copy_model = copy.deepcopy(model)
        monkeypatch.setattr(layers, "PACK_DISTINCT", pack)
        out = copy_model(points, loc)
        (out["smpl_joints"].square().sum() + out["joints_kpo"].sin().sum()).backward()
        results[pack] = (out, {k: p.grad for k, p in copy_model.named_parameters() if p.grad is not None})
    (out, grads), (out_0, grads_0) = results[True], results[False]
    for key in ("joints_tbt", "joints_kpo", "smpl_joints", "rotmat"):
        assert torch.allclose(out[key], out_0[key], atol=1e-10), key
    assert grads.keys() == grads_0.keys()
    for name, grad in grads.items():  # a Linear's bias before BatchNorm: zero up to rounding in both
        assert torch.allclose(grad, grads_0[name], atol=1e-8 * max(float(grads_0[name].abs().max()), 1.0)), name


@pytest.mark.parametrize("mode", ["kpo", "short"])
def test_fused_candidate_scoring_equals_the_formula(body32, mode):
    """The KPO's candidate scoring one window at a time (``_CandidateAttention``, hidden recomputed
    in the backward) gives what autograd over the whole (B, L_j, 25, L_i, d) formula gives: refined
    positions and every gradient (parameters and inputs), masked sources included (a window of 2
    frames, or the previous frame only)."""
    from livehps.models.livehps_pp import PoseOptimizer

    torch.manual_seed(0)
    optimizer = build_model("livehps++", small(optimizer=mode, kpo_window=2), body=body32).optimizer.double()
    with torch.no_grad():  # a correction head of zeros would hide the context's gradient
        optimizer.correction[-1].weight.normal_(std=0.1)
    inputs = [
        torch.randn(3, 7, 25, 3, dtype=torch.float64),
        0.05 * torch.randn(3, 7, 25, 3, dtype=torch.float64),
        torch.randn(3, 7, small().feature_dim, dtype=torch.float64),
        torch.randn(3, 7, 3, dtype=torch.float64),
    ]
    upstream = torch.randn(3, 7, 25, 3, dtype=torch.float64)
    results = []
    for fused in (True, False):
        PoseOptimizer.fused = fused
        leaves = [tensor.clone().requires_grad_() for tensor in inputs]
        optimizer.zero_grad()
        try:
            refined = optimizer(*leaves)
        finally:
            PoseOptimizer.fused = True
        (refined * upstream).sum().backward()
        results.append([refined.detach()] + [leaf.grad for leaf in leaves]
                       + [parameter.grad.clone() for parameter in optimizer.parameters()])  # fmt: skip
    assert len(results[0]) == 5 + len(list(optimizer.parameters()))
    for ours, theirs in zip(*results, strict=True):
        assert torch.allclose(ours, theirs, atol=1e-10), (ours - theirs).abs().max()
    assert results[0][-1].abs().sum() > 0  # the gradients are not trivially zero


def test_translation_variants_replace_only_the_translation(body32, sequences):
    """Table 2's translation rows: the same pose path, another translation estimator."""
    batch = windows(sequences, 8)
    torch.manual_seed(0)
    full = build_model("livehps++", small(), body=body32).eval()
    state = {k: v for k, v in full.state_dict().items()}
    with torch.no_grad():
        ours = full(batch["points"], batch["loc"])
    fit = Stage("kpo", 1, ["nvp", "kpo"], ["velocity", "optimizer", "translation"])
    for mode in ("average", "lip", "livehps"):
        model = build_model("livehps++", small(translation=mode), body=body32)
        assert model.load_state_dict(state, strict=False).missing_keys == [
            k for k in model.state_dict() if k.startswith("translation.")
        ]
        with torch.no_grad():
            out = model.eval()(batch["points"], batch["loc"])
        # the joints are refined exactly as in the full model; the translation is not KPO's
        assert torch.allclose(out["joints_kpo"], ours["joints_kpo"], atol=1e-5), mode
        assert "velocity_translation" not in out
        assert not torch.allclose(out["translation_kpo"], ours["translation_kpo"], atol=1e-3), mode
        assert torch.allclose(out["smpl_joints"][:, :, 0], out["translation_kpo"], atol=1e-4)
        if mode == "average":
            assert model.translation is None  # the point mean, rotated into the sensor frame and back
            assert torch.allclose(out["translation_kpo"], batch["loc"], atol=1e-5)
            continue
        # the estimator is trained by the KPO translation term; LiveHPS's reads the refined joints,
        # so that term reaches the KPO too, LIP's reads the tracker's feature only
        model.train()
        set_trainable(model, fit.train)
        model.zero_grad()
        losses = step_losses(model, batch, fit, LossWeights())
        assert "velocity_translation" not in losses
        losses["kpo_translation"].backward()
        assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.translation.parameters()), mode
        kpo_moved = any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.optimizer.parameters())
        assert kpo_moved == (mode == "livehps"), mode
    with pytest.raises(ValueError, match="translation"):
        small(translation="gps")
    with pytest.raises(ValueError, match="needs an optimizer"):
        small(translation="livehps", optimizer="none")


def test_small_model_overfits_two_windows(body32, sequences):
    """<= 2 minutes: the refined joints reach < 20 mm on the windows it trains on."""
    torch.manual_seed(0)
    batch = windows(sequences, 8)
    model = build_model("livehps++", small(), body=body32)
    stage = Stage("fit", 1, ["tbt", "nvp", "kpo", "smpl"], ["tracker", "velocity", "optimizer", "rotation", "shape"])
    parameters = set_trainable(model, stage.train)
    optimizer = torch.optim.AdamW(parameters, lr=3e-3, weight_decay=0.0)
    steps = 600
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=3e-3, total_steps=steps, pct_start=0.1)

    def errors() -> tuple[float, float]:
        with torch.no_grad():
            out = model(batch["points"], batch["loc"])
        return tuple(
            1000 * float((out[k] - batch["joints"]).norm(dim=-1).mean()) for k in ("joints_kpo", "smpl_joints")
        )

    before = errors()
    start = time.perf_counter()
    for _ in range(steps):
        loss = sum(step_losses(model, batch, stage, LossWeights()).values())
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(parameters, 1.0)
        optimizer.step()
        schedule.step()
    kpo, smpl = errors()
    seconds = time.perf_counter() - start
    print(f"joints: {before[0]:.0f} -> {kpo:.1f} mm (KPO), {before[1]:.0f} -> {smpl:.1f} mm (SMPL) in {seconds:.0f} s")
    assert kpo < 20.0 and smpl < 45.0 and smpl < before[1] / 10


def make_split(tmp_path, sequences, name="train"):
    for index, arrays in enumerate(sequences):
        write_part(part_path(tmp_path, name, index), arrays)
    return merge_split(tmp_path, name, list(range(len(sequences))))


def tiny_train_yaml(tmp_path, data, steps=(3, 3)) -> str:
    config = {"model": "small", "batch_size": 2, "warmup_steps": 1, "checkpoint_every": 1,
              "validate_every": 100, "train_data": [str(data)], "threads": 1,
              "model_overrides": {"window": 8, "attention_dim": 16, "feature_dim": 64},
              "stages": [{"name": "guidance", "steps": steps[0], "losses": ["guidance"], "train": ["guidance"]},
                         {"name": "all", "steps": steps[1], "losses": ["distill", "tbt", "nvp", "kpo", "smpl"],
                          "train": ["tracker", "velocity", "optimizer", "rotation", "shape"]}]}  # fmt: skip
    path = tmp_path / "tiny_train.yaml"
    path.write_text(yaml.safe_dump(config))
    return str(path)


def test_validation_reports_the_paper_metrics(tmp_path, sequences, body32):
    """Validation gives the standard metrics per window: J Err (PST) is the global SMPL joint error
    and J Err (PS) the root-aligned one, as computed directly from the model's output."""
    from livehps.train.config import TrainConfig
    from livehps.train.data import WindowDataset
    from livehps.train.loop import validate

    torch.manual_seed(0)
    dataset = WindowDataset([str(make_split(tmp_path, sequences))], window=8, stride=8)
    model = build_model("livehps++", small(window=8), body=body32).eval()
    figures = validate(model, dataset, TrainConfig(batch_size=3, val_windows=4))
    batch = {key: torch.stack([dataset[i][key] for i in range(4)]) for key in dataset[0]}
    with torch.no_grad():
        joints = model(batch["points"], batch["loc"])["smpl_joints"]
    direct = 1000 * float((joints - batch["joints"]).norm(dim=-1).mean())
    local = (joints - joints[:, :, :1]) - (batch["joints"] - batch["joints"][:, :, :1])
    assert figures["j_err_pst"] == pytest.approx(direct, rel=1e-3) and figures["joint_error_mm"] == figures["j_err_pst"]
    assert figures["j_err_ps"] == pytest.approx(1000 * float(local.norm(dim=-1).mean()), rel=1e-3)
    assert figures["v_err_ps"] > 0 and 0 < figures["ang_err"] < 180 and figures["jitter"] > 0


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, sequences):
    """A tiny 4 + 16-step schedule run without interruption: (train command, its final checkpoint).
    16 steps in the second stage: a kill after step 8 must land before the run ends, on a fast machine too."""
    folder = tmp_path_factory.mktemp("whole")
    config = tiny_train_yaml(folder, make_split(folder, sequences), steps=(4, 16))
    command = [sys.executable, "-m", "livehps.cli", "train", "--config", config]
    environment = os.environ | {"OMP_NUM_THREADS": "1"}
    subprocess.run([*command, "--out", str(folder / "whole")], check=True, capture_output=True, env=environment)
    return command, torch.load(folder / "whole" / "checkpoint.pt", weights_only=True)


@pytest.mark.parametrize("kill_after", [2, 4, 8])  # in the first stage, on the stage boundary (4), in the second
def test_killed_training_resumes_to_the_same_weights(tmp_path, uninterrupted, kill_after):
    """SIGKILL once the checkpoint reaches ``kill_after`` (wherever the process is then: inside a
    step, inside a checkpoint write), then --resume: bit-identical to the uninterrupted run."""
    command, whole = uninterrupted
    environment = os.environ | {"OMP_NUM_THREADS": "1"}
    killed = tmp_path / "killed"
    process = subprocess.Popen([*command, "--out", str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               env=environment)  # fmt: skip
    deadline = time.time() + 120
    while time.time() < deadline:
        if (killed / "checkpoint.pt").exists():
            try:
                if torch.load(killed / "checkpoint.pt", weights_only=True)["step"] >= kill_after:
                    break
            except (RuntimeError, EOFError, KeyError):
                pass  # being replaced right now
        time.sleep(0.02)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    interrupted_at = torch.load(killed / "checkpoint.pt", weights_only=True)["step"]
    assert kill_after <= interrupted_at < 20, interrupted_at
    subprocess.run([*command, "--out", str(killed), "--resume"], check=True, capture_output=True, env=environment)
    resumed = torch.load(killed / "checkpoint.pt", weights_only=True)
    assert whole["step"] == resumed["step"] == 20
    for key, value in whole["model"].items():
        assert torch.equal(value, resumed["model"][key]), key


def test_checkpoint_refuses_another_body_model(tmp_path, sequences, body32):
    config = tiny_train_yaml(tmp_path, make_split(tmp_path, sequences), steps=(1, 1))
    subprocess.run([sys.executable, "-m", "livehps.cli", "train", "--config", config, "--out", str(tmp_path / "run")],
                   check=True, capture_output=True)  # fmt: skip
    checkpoint = tmp_path / "run" / "checkpoint.pt"
    state = load_checkpoint(checkpoint, body32)  # weights_only=True inside
    assert state["body_digest"] == body32.digest and state["code_version"]
    model = model_from_checkpoint(checkpoint, body32)
    assert not model.training
    other = BodyModel(dataclasses.replace(load_body_model_data(), v_template=load_body_model_data().v_template * 1.01))
    with pytest.raises(CheckpointError, match="made for body model"):
        load_checkpoint(checkpoint, other)


def test_two_process_ddp_training(tmp_path, sequences):
    config = tiny_train_yaml(tmp_path, make_split(tmp_path, sequences), steps=(1, 2))
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29517",
               "-m", "livehps.cli", "train", "--config", config, "--out", str(tmp_path / "ddp")]  # fmt: skip
    result = subprocess.run(
        command, capture_output=True, text=True, env=os.environ | {"OMP_NUM_THREADS": "1"}, timeout=300
    )
    assert result.returncode == 0, result.stderr[-2000:]
    state = torch.load(tmp_path / "ddp" / "checkpoint.pt", weights_only=True)
    assert state["world_size"] == 2 and state["step"] == 3
    assert all(torch.isfinite(v).all() for v in state["model"].values() if v.is_floating_point())
    assert np.isfinite(sum(float(v.float().sum()) for v in state["model"].values()))


def test_guidance_losses_skip_frames_without_human_points():
    from livehps.train.losses import guidance_loss

    joints = torch.zeros(1, 4, 24, 3)
    batch = {"joints": joints, "translation": joints[:, :, 0], "human_loc": torch.zeros(1, 4, 3),
             "has_human": torch.tensor([[True, True, False, False]])}  # fmt: skip
    guided = {"joints": torch.zeros(1, 4, 24, 3), "offset": torch.zeros(1, 4, 3)}
    guided["joints"][0, 2:] += 5.0  # wildly wrong where the teacher saw nothing
    losses = guidance_loss(guided, batch)
    assert float(losses["guidance_joints"]) == 0.0 and float(losses["guidance_translation"]) == 0.0
    guided["joints"][0, 0] += 1.0  # 24 joints x 3 coordinates x 1 m^2, averaged over the 2 seen frames
    assert float(guidance_loss(guided, batch)["guidance_joints"]) == pytest.approx(24 * 3 / 2)


def test_euclidean_joint_loss_scores_distance_and_picks_the_likelier_side():
    """``joint_loss: euclidean``: the joint terms become the summed per-joint distance (J Err's own
    measure); fitted to targets 3:2 on either side, the squared loss settles between them (a
    collapsed body), the distance on the majority side."""
    from livehps.train.losses import LossWeights, joint_distance, network_losses

    target = torch.zeros(1, 2, 24, 3)
    prediction = target.clone()
    prediction[..., 0] += 0.3
    prediction[..., 1] += 0.4  # every joint 0.5 m off
    exact = 24 * ((0.25 + 1e-6) ** 0.5 - 1e-3)  # 0.5 m, smoothed within 1 mm of zero
    assert float(joint_distance(prediction, target)) == pytest.approx(exact, abs=1e-4)
    out = {"joints_tbt": prediction, "translation_tbt": torch.zeros(1, 2, 3)}
    batch = {"joints": target, "translation": torch.zeros(1, 2, 3)}
    squared = network_losses(out, batch, None, LossWeights(), {"tbt"})["tbt_joints"]
    distance = network_losses(out, batch, None, LossWeights(joint_error="euclidean"), {"tbt"})["tbt_joints"]
    assert float(squared) == pytest.approx(24 * 0.25, abs=1e-4) and float(distance) == pytest.approx(exact, abs=1e-4)
    with pytest.raises(ValueError, match="joint loss"):
        LossWeights(joint_error="huber")
    sides = torch.tensor([1.0, 1.0, 1.0, -1.0, -1.0]).view(5, 1, 1, 1) * torch.tensor([1.0, 0.0, 0.0])
    fitted = {}
    for kind in ("squared", "euclidean"):
        guess = torch.zeros(1, 1, 1, 3, requires_grad=True)
        optimiser = torch.optim.Adam([guess], lr=0.02)
        for _ in range(400):
            optimiser.zero_grad()
            joint = network_losses({"joints_tbt": guess.expand(5, 1, 1, 3), "translation_tbt": torch.zeros(5, 1, 3)},
                                   {"joints": sides, "translation": torch.zeros(5, 1, 3)}, None,
                                   LossWeights(joint_error=kind), {"tbt"})["tbt_joints"]  # fmt: skip
            joint.backward()
            optimiser.step()
        fitted[kind] = float(guess[0, 0, 0, 0])
    assert fitted["squared"] == pytest.approx(0.2, abs=0.02) and fitted["euclidean"] > 0.9


def test_acceleration_term_scores_jitter_not_a_constant_offset():
    """``accel_loss``: the KPO and solver joint terms add the error of the joints' second differences
    at that share of their weight; a constant offset costs nothing extra, frame-to-frame jitter does;
    0 (the paper) leaves the terms as they were."""
    from livehps.train.losses import LossWeights, network_losses

    torch.manual_seed(5)
    target = torch.cumsum(0.05 * torch.randn(2, 8, 24, 3), dim=1)  # a moving body
    offset = target + 0.1
    jitter = offset + 0.02 * torch.tensor([1.0, -1.0]).repeat(4).view(1, 8, 1, 1)
    batch = {"joints": target, "translation": torch.zeros(2, 8, 3)}

    def kpo(prediction, weight):
        out = {"joints_kpo": prediction, "translation_kpo": torch.zeros(2, 8, 3), "velocity": torch.zeros_like(target)}
        weights = LossWeights(joint_error="euclidean", acceleration=weight)
        return float(network_losses(out, batch, None, weights, {"kpo"})["kpo_joints"])

    assert kpo(offset, 0.5) == pytest.approx(kpo(offset, 0.0), rel=1e-5)
    # the alternating 2 cm (x, y, z) jitter: second differences of 4 * 2 cm * sqrt(3) per joint
    extra = 0.5 * 24 * 4 * 0.02 * 3**0.5
    assert kpo(jitter, 0.5) - kpo(jitter, 0.0) == pytest.approx(extra, rel=0.05)
    with pytest.raises(ValueError, match="acceleration"):
        LossWeights(acceleration=-1.0)


def test_training_windows_come_from_memory_with_the_stored_values(tmp_path, sequences):
    """The dataset decodes the split once; every window equals a direct HDF5 read of it, and the
    IMU readings exist only when asked for."""
    from livehps.synth.storage import SynthSplit
    from livehps.train.data import WindowDataset

    path = make_split(tmp_path, sequences)
    dataset = WindowDataset([str(path)], window=8, stride=4, with_imu=False)
    with_imu = WindowDataset([str(path)], window=8, stride=4)
    split = SynthSplit(path)
    for item in (0, len(dataset) - 1):
        _, sequence, start = dataset.index[item]
        reference = window_tensors(split.window(sequence, start, 8, KEYS), imu_seed=None)
        got = dataset[item]
        assert sorted(got) == sorted(reference) and "imu" not in got
        assert all(torch.equal(got[key], reference[key]) for key in reference)
        assert with_imu[item]["imu"].shape == (8, 4, 12)


def test_mirror_augmentation_adds_the_mirrored_scene_with_matching_targets(tmp_path, sequences, body32):
    """``mirror=True`` doubles the windows; the second half is the first mirrored across the
    sensor's x = 0 plane: inputs reflected, and the mirrored pose and translation pose the body
    model onto the reflected, left-right swapped joints (to 1 mm; the ground truth in the split is
    posed to 1e-6). Mirroring twice gives the window back."""
    from livehps.body import posed
    from livehps.body.skeleton import MIRROR
    from livehps.train.data import WindowDataset, mirror_window

    path = make_split(tmp_path, sequences)
    plain = WindowDataset([str(path)], window=8, stride=4, with_imu=False)
    doubled = WindowDataset([str(path)], window=8, stride=4, with_imu=False, mirror=True)
    assert len(doubled) == 2 * len(plain)
    sign = torch.tensor([-1.0, 1.0, 1.0])
    for item in (0, len(plain) - 1):
        original, mirrored = plain[item], doubled[len(plain) + item]
        assert torch.equal(doubled[item]["points"], original["points"])
        for key in ("points", "loc", "human_points", "human_loc", "translation"):
            assert torch.allclose(mirrored[key], original[key] * sign, atol=1e-6), key
        assert torch.equal(mirrored["has_human"], original["has_human"])
        assert torch.equal(mirrored["betas"], original["betas"])
        assert not torch.allclose(mirrored["poses"], original["poses"])
        betas = np.repeat(mirrored["betas"].double().numpy()[None], 8, 0)
        body = posed(body32, mirrored["poses"].double().numpy(), betas, mirrored["smpl_trans"].double().numpy())
        reflected = original["joints"][:, list(MIRROR)] * sign
        assert np.abs(body["joints"] - reflected.double().numpy()).max() < 1e-3
        assert torch.allclose(mirrored["joints"], reflected)
    _, sequence, start = plain.index[-1]
    first = int(plain.splits[0].seq_offsets[sequence]) + start
    raw = {key: values[first : first + 8] for key, values in plain.arrays[0].items()}
    twice = mirror_window(mirror_window(raw))
    assert all(np.allclose(twice[key], raw[key], atol=1e-6) for key in raw)
    # the train config's switch reaches the training windows: the same seed draws other batches
    from livehps.train.loop import train, train_config

    config = train_config(tiny_train_yaml(tmp_path, path, steps=(1, 1)))
    trained = {}
    for mirror in (False, True):
        config.mirror_augment = mirror
        train(config, tmp_path / f"mirror_{mirror}", progress=False)
        trained[mirror] = torch.load(tmp_path / f"mirror_{mirror}" / "checkpoint.pt", weights_only=True)["model"]
    assert any(not torch.equal(value, trained[True][key]) for key, value in trained[False].items())


def test_training_reports_its_flops_and_utilisation(tmp_path, sequences):
    """The FLOP counter agrees with the analytic count of a Linear layer (forward 2NIO, backward
    twice that); a training run writes FLOPs per window, GFLOP/s and utilisation per stage; a stage
    with its own batch size draws that many windows a step (the others the config's)."""
    import json

    from livehps.train.flops import count_flops, peak_flops

    layer = torch.nn.Linear(64, 32)
    inputs = torch.randn(100, 64, requires_grad=True)
    _, flops = count_flops(lambda: layer(inputs).sum().backward())
    assert flops == 3 * 2 * 100 * 64 * 32
    assert 1e8 < peak_flops(torch.float32, tmp_path / "peak.json") < 1e14
    assert (tmp_path / "peak.json").exists()
    config = tiny_train_yaml(tmp_path, make_split(tmp_path, sequences), steps=(2, 2))
    fields = yaml.safe_load(Path(config).read_text())
    fields["stages"][1]["batch_size"] = 3
    Path(config).write_text(yaml.safe_dump(fields))
    from typer.testing import CliRunner

    from livehps.cli import app

    result = CliRunner().invoke(app, ["train", "--config", config, "--out", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())["throughput"]
    assert set(summary) == {"guidance", "all", "schedule"}
    assert summary["all"]["gflop_per_window"] > summary["guidance"]["gflop_per_window"] > 0
    assert summary["guidance"]["windows"] == 2 * 2 and summary["all"]["windows"] == 2 * 3
    assert 0 < summary["schedule"]["utilisation"] < 2 and summary["schedule"]["windows"] == 10
    fields["stages"][1]["batch_size"] = -1
    Path(config).write_text(yaml.safe_dump(fields))
    result = CliRunner().invoke(app, ["train", "--config", config, "--out", str(tmp_path / "bad")])
    assert result.exit_code != 0 and "stage all: batch_size -1" in result.output, result.output


def test_cli_stop_after_leaves_a_checkpoint_there_and_resume_finishes(tmp_path, sequences):
    """``livehps train --stop-after N`` stops at step N with a checkpoint at N even where N is no
    multiple of ``checkpoint_every``; ``--resume`` then runs the schedule to its end."""
    from typer.testing import CliRunner

    from livehps.cli import app

    path = tiny_train_yaml(tmp_path, make_split(tmp_path, sequences), steps=(2, 2))
    config = yaml.safe_load(Path(path).read_text()) | {"checkpoint_every": 100}
    Path(path).write_text(yaml.safe_dump(config))
    run = ["train", "--config", path, "--out", str(tmp_path / "run")]
    result = CliRunner().invoke(app, [*run, "--stop-after", "3"])
    assert result.exit_code == 0, result.output
    assert torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)["step"] == 3
    result = CliRunner().invoke(app, [*run, "--resume"])
    assert result.exit_code == 0, result.output
    assert torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)["step"] == 4


def test_resume_from_a_checkpoint_on_a_stage_boundary(tmp_path, sequences):
    """A run stopped exactly where a stage ends resumes (the next stage's fresh optimiser) and ends
    with the weights of an uninterrupted run."""
    from livehps.train.loop import train, train_config

    config = train_config(tiny_train_yaml(tmp_path, make_split(tmp_path, sequences), steps=(2, 2)))
    train(config, tmp_path / "whole", progress=False)
    train(config, tmp_path / "stopped", progress=False, stop_after=2)
    assert torch.load(tmp_path / "stopped" / "checkpoint.pt", weights_only=True)["step"] == 2
    train(config, tmp_path / "stopped", resume=True, progress=False)
    whole = torch.load(tmp_path / "whole" / "checkpoint.pt", weights_only=True)
    resumed = torch.load(tmp_path / "stopped" / "checkpoint.pt", weights_only=True)
    assert whole["step"] == resumed["step"] == 4
    for key, value in whole["model"].items():
        assert torch.equal(value, resumed["model"][key]), key


def test_training_starts_from_given_weights(tmp_path, sequences, body32):
    """``train --init``: the run starts from the file's weights (a slim file: the guidance network
    starts fresh), the stage's frozen modules keep them; another model config is refused by key."""
    from livehps.config import to_dict
    from livehps.train.loop import start_from

    data = make_split(tmp_path, sequences)
    config = tiny_train_yaml(tmp_path, data, steps=(1, 1))
    subprocess.run([sys.executable, "-m", "livehps.cli", "train", "--config", config, "--out", str(tmp_path / "a")],
                   check=True, capture_output=True)  # fmt: skip
    slim = tmp_path / "slim.pt"
    trained = model_from_checkpoint(tmp_path / "a" / "checkpoint.pt", body32)
    save_model(slim, trained, "livehps++", body32)
    settings = yaml.safe_load(Path(config).read_text())
    settings["stages"] = [{"name": "solver", "steps": 1, "losses": ["smpl"], "train": ["rotation", "shape"]}]
    Path(config).write_text(yaml.safe_dump(settings))
    subprocess.run([sys.executable, "-m", "livehps.cli", "train", "--config", config, "--out", str(tmp_path / "b"),
                    "--init", str(slim)], check=True, capture_output=True)  # fmt: skip
    continued = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=True)["model"]
    start = torch.load(slim, weights_only=True)["model"]
    assert all(torch.equal(continued[k], v) for k, v in start.items() if k.startswith("tracker."))
    assert any(not torch.equal(continued[k], v) for k, v in start.items() if k.startswith("rotation."))
    model_cfg = model_config("small", settings["model_overrides"])
    fresh = build_model("livehps++", model_cfg, body=body32)
    assert start_from(fresh, str(slim), body32, "livehps++", model_cfg) == ["guidance"]
    other = model_config("small", {**settings["model_overrides"], "kpo_window": 4})
    with pytest.raises(CheckpointError, match="kpo_window"):
        start_from(build_model("livehps++", other, body=body32), str(slim), body32, "livehps++", other)
    assert to_dict(model_cfg)["feature_dim"] == 64


def assert_computes_the_same(model, widened, batch, keys, atol: float = 2e-5) -> None:
    """``widened`` gives ``model``'s outputs ``keys`` on ``batch`` in eval and in training mode."""
    for mode in ("eval", "train"):
        model.train(mode == "train"), widened.train(mode == "train")
        with torch.no_grad():
            before, after = model(batch["points"], batch["loc"]), widened(batch["points"], batch["loc"])
        for key in keys:
            assert torch.allclose(before[key], after[key], atol=atol), (mode, key)


def test_widened_tracker_computes_the_same_and_trains_apart(tmp_path, sequences, body32):
    """Net2WiderNet (models/widen.py): a trained network widened in its per-point layers, pooled
    feature, GRU and joints decoder gives the same outputs (eval and training mode, every
    intermediate); ``start_from`` widens a narrower file; after one SGD step the copied units
    differ (the random shares break the symmetry; not under Adam: the next test); narrowing and a
    change of depth are refused."""
    from livehps.models.widen import widened_state
    from livehps.train.loop import start_from

    torch.manual_seed(0)
    narrow = small(window=8, feature_dim=64, attention_dim=16, use_guidance=True)
    wide = dataclasses.replace(
        narrow, name="wide", point_dims=(40, 80), global_dim=96, tracker_hidden=48, decoder_dims=(64, 40)
    )
    model = build_model("livehps++", narrow, body=body32)
    for module in model.modules():  # BatchNorm statistics unlike the defaults, so copying them is tested
        if isinstance(module, torch.nn.BatchNorm1d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
            module.weight.data.uniform_(0.5, 1.5)
    batch = windows(sequences, 8)
    widened = build_model("livehps++", wide, body=body32)
    widened.load_state_dict(widened_state(model.state_dict(), narrow, wide))

    def size(network):
        return sum(p.numel() for p in network.tracker.parameters())

    assert size(widened) > 1.5 * size(model)
    keys = ("joints_tbt", "translation_tbt", "velocity", "joints_kpo", "rot6d", "betas", "smpl_joints")
    assert_computes_the_same(model, widened, batch, keys)
    model.eval(), widened.eval()
    guided = (model.guide, widened.guide)
    args = (batch["human_points"], batch["human_loc"], batch["translation"])
    with torch.no_grad():
        assert torch.allclose(guided[0](*args)["joints"], guided[1](*args)["joints"], atol=2e-5)
    slim = tmp_path / "narrow.pt"
    save_model(slim, model, "livehps++", body32)
    fresh = build_model("livehps++", wide, body=body32)
    assert start_from(fresh, str(slim), body32, "livehps++", wide) == ["guidance"]
    optimiser = torch.optim.SGD(fresh.tracker.parameters(), lr=0.1)
    out = fresh.train()(batch["points"], batch["loc"])
    (out["joints_tbt"] - batch["joints"]).square().sum().backward()
    optimiser.step()
    start = widened.tracker.points.point_layers[0][0].weight  # units 32..39 copy some of units 0..31
    source = [int(torch.nonzero((start[:32] == start[j]).all(1))[0]) for j in range(32, 40)]
    trained = fresh.tracker.points.point_layers[0][0].weight
    assert all(not torch.allclose(trained[j], trained[i]) for j, i in zip(range(32, 40), source, strict=True))
    with pytest.raises(ValueError, match="narrow"):
        widened_state(widened.state_dict(), wide, narrow)
    with pytest.raises(ValueError, match="depth"):
        widened_state(model.state_dict(), narrow, dataclasses.replace(narrow, point_dims=(32, 64, 64)))
    with pytest.raises(ValueError, match="attention_dim"):
        widened_state(model.state_dict(), narrow, dataclasses.replace(wide, attention_dim=32))


def test_fresh_widening_computes_the_same_and_its_units_learn_apart_under_adam(sequences, body32):
    """``widened_state(fresh=True)``: new units drawn at random, read by zero weights, give the
    same outputs (eval and training mode); under Adam (the trainer's optimiser) Net2WiderNet's
    copies stay near their sources while fresh units start, and stay, apart from every old unit."""
    from livehps.models.widen import widened_state

    torch.manual_seed(0)
    narrow = small(window=8, feature_dim=64, attention_dim=16)
    wide = dataclasses.replace(narrow, name="wide", point_dims=(40, 80), global_dim=96, tracker_hidden=48,
                               decoder_dims=(64, 40))  # fmt: skip
    model = build_model("livehps++", narrow, body=body32)
    batch = windows(sequences, 8)
    key = "tracker.points.global_layer.0.weight"

    def parted(state) -> float:
        """Median distance of the pooled layer's new units to their nearest old unit / old norm."""
        old, new = state[key][:64], state[key][64:]
        return float((torch.cdist(new, old).min(1).values / old.norm(dim=1).mean()).median())

    result = {}
    for fresh in (False, True):
        widened = build_model("livehps++", wide, body=body32)
        widened.load_state_dict(widened_state(model.state_dict(), narrow, wide, seed=1, fresh=fresh))
        keys = ("joints_tbt", "velocity", "joints_kpo", "rot6d", "betas", "smpl_joints")
        assert_computes_the_same(model, widened, batch, keys)
        optimiser = torch.optim.Adam(widened.tracker.parameters(), lr=1e-3)
        for _ in range(5):
            optimiser.zero_grad()
            out = widened(batch["points"], batch["loc"])
            (out["joints_tbt"] - batch["joints"]).square().sum().backward()
            optimiser.step()
        result[fresh] = parted({k: v.detach() for k, v in widened.state_dict().items()})
    assert result[False] < 0.05, result  # copies: still within a few % of their sources
    assert result[True] > 0.5, result  # fresh: as far from the old units as old units from each other


def test_refreshing_duplicate_units_keeps_the_outputs_and_leaves_no_duplicates(sequences, body32):
    """``refresh_duplicates``: a Net2WiderNet-widened tracker (every added unit an exact copy) has
    its copies found in every widened layer and redrawn; the outputs stay the same (the pair's
    outgoing weights summed on the representative) and no layer holds a duplicate any more."""
    from livehps.models.widen import _tracker_layers, _unit_rows, duplicate_units, refresh_duplicates, widened_state

    torch.manual_seed(0)
    narrow = small(window=8, feature_dim=64, attention_dim=16)
    wide = dataclasses.replace(narrow, name="wide", point_dims=(40, 80), tracker_hidden=48, decoder_dims=(64, 40))
    model = build_model("livehps++", narrow, body=body32).eval()
    widened = build_model("livehps++", wide, body=body32).eval()
    state = widened_state(model.state_dict(), narrow, wide)
    refreshed = refresh_duplicates(state, wide)
    added = {"tracker.points.point_layers.0.0": 8, "tracker.points.point_layers.1.0": 16, "tracker.gru_l0": 16,
             "tracker.gru_l0_reverse": 16, "tracker.joints.0": 32, "tracker.joints.2": 8}  # fmt: skip
    for name, copies in added.items():
        assert refreshed[name] >= copies, (name, refreshed)
    assert refreshed["tracker.points.global_layer.0"] == 0
    widened.load_state_dict(state)
    batch = windows(sequences, 8)
    with torch.no_grad():
        before, after = model(batch["points"], batch["loc"]), widened(batch["points"], batch["loc"])
    for name in ("joints_tbt", "velocity", "joints_kpo", "rot6d", "betas", "smpl_joints"):
        assert torch.allclose(before[name], after[name], atol=5e-5), name
    for layer in _tracker_layers(state, "tracker", wide, "velocity.key.weight"):
        assert duplicate_units(_unit_rows(state, layer), 0.1) == {}, layer


def test_frozen_outputs_are_cached_and_train_as_the_full_forward(tmp_path, sequences, monkeypatch):
    """A stage that trains the solver alone reads the cached solver inputs, a distillation stage the
    cached teacher feature: the weights equal those of the uncached run (to float rounding), and a
    run stopped inside a cached stage resumes bit-identical to the uninterrupted one. A later
    distillation stage takes the earlier stage's teacher cache while the guidance network is
    unchanged, and builds it again after a stage that trains it."""
    from livehps.train import loop
    from livehps.train.data import WindowDataset
    from livehps.train.loop import cacheable, frozen_outputs, train, train_config

    data = make_split(tmp_path, sequences)
    distill = {"losses": ["distill", "tbt"], "train": ["tracker"], "steps": 6}
    stages = [{"name": "solver", "steps": 6, "losses": ["smpl"], "train": ["rotation", "shape"]},
              {"name": "tbt", **distill}, {"name": "tbt_again", **distill},
              {"name": "guidance", "steps": 6, "losses": ["guidance"], "train": ["guidance"]},
              {"name": "tbt_last", **distill}]  # fmt: skip
    built = []
    monkeypatch.setattr(loop, "frozen_outputs", lambda *args, **kw: built.append(sorted(args[2])) or
                        frozen_outputs(*args, **kw))  # fmt: skip

    def config(cache: bool):
        overrides = {"batch_size": 2, "warmup_steps": 1, "checkpoint_every": 1, "validate_every": 100,
                     "train_data": [str(data)], "threads": 1, "stages": stages, "cache_frozen": cache,
                     "model_overrides": {"window": 8, "attention_dim": 16, "feature_dim": 64}}  # fmt: skip
        return train_config("small", overrides)

    runs = {}
    for name, cache, stop in (("plain", False, None), ("cached", True, None), ("resumed", True, 9)):
        torch.manual_seed(0)
        train(config(cache), tmp_path / name, progress=False, stop_after=stop)
        if stop:
            train(config(cache), tmp_path / name, resume=True, progress=False)
        runs[name] = torch.load(tmp_path / name / "checkpoint.pt", weights_only=True)["model"]
    for key, value in runs["cached"].items():
        assert torch.equal(value, runs["resumed"][key]), key
    # the cached run ("tbt_again" reuses "tbt"'s), the run stopped inside "tbt", its resumption
    assert built == [["solver_inputs"], ["teacher"], ["teacher"]] + [["solver_inputs"], ["teacher"]] + [["teacher"]] * 2
    dataset = WindowDataset([str(data)], 8, stride=2)
    batch = {key: torch.stack([dataset[i][key] for i in (4, 1)]) for key in dataset[0]}
    # compared by what they compute: weights no loss sees (a bias before BatchNorm, an attention
    # key bias) follow Adam's normalised rounding noise; BatchNorm in training mode cancels the former
    outputs = {}
    for name in ("plain", "cached"):
        model = build_model("livehps++", model_config("small", {"window": 8, "attention_dim": 16, "feature_dim": 64}))
        model.load_state_dict(runs[name])
        with torch.no_grad():
            if name == "plain":
                inputs = model.eval().solver_inputs(batch["points"], batch["loc"])
            outputs[name] = model.eval()(batch["points"], batch["loc"], solver_inputs=inputs)["smpl_joints"]
            outputs[name + " tracker"] = model.train()(batch["points"], batch["loc"], until="tbt")["joints_tbt"]
    assert torch.allclose(outputs["plain"], outputs["cached"], atol=1e-5)
    assert torch.allclose(outputs["plain tracker"], outputs["cached tracker"], atol=1e-4)

    kinds = [cacheable(model, Stage(**stage)) for stage in stages]
    assert kinds == [{"solver_inputs"}, {"teacher"}, {"teacher"}, set(), {"teacher"}]
    set_trainable(model, ["rotation", "shape"])
    cache = frozen_outputs(model, dataset, {"teacher", "solver_inputs"}, chunk=3)
    with torch.no_grad():
        full = model(batch["points"], batch["loc"])
        cached = model(
            batch["points"], batch["loc"], solver_inputs={k: v[[4, 1]] for k, v in cache["solver_inputs"].items()}
        )
        teacher = model.guide(batch["human_points"], batch["human_loc"], batch["translation"])["feature"]
    assert len(cache["solver_inputs"]["feature"]) == len(dataset)
    assert torch.allclose(cache["teacher"]["feature"][[4, 1]], teacher, atol=1e-5)
    for key in ("smpl_joints", "rot6d", "betas", "vertices", "joints_kpo"):
        assert torch.allclose(cached[key], full[key], atol=1e-5), key


def test_fast_attention_matches_pytorch_attention():
    """``FastAttention`` gives PyTorch's ``nn.MultiheadAttention`` outputs and gradients (cross- and
    self-attention, keys short enough for the explicit softmax and too many for it: ``SHORT_KEYS``)
    and falls back to it where a mask is given."""
    from livehps.models.layers import SHORT_KEYS, FastAttention, fast_attention

    torch.manual_seed(0)
    reference = torch.nn.MultiheadAttention(16, 4, batch_first=True)
    fast = fast_attention(torch.nn.Sequential(torch.nn.MultiheadAttention(16, 4, batch_first=True)))[0]
    assert type(fast) is FastAttention
    fast.load_state_dict(reference.state_dict())
    query, keys = torch.randn(3, 5, 16, requires_grad=True), torch.randn(3, 7, 16, requires_grad=True)
    many_keys = torch.randn(3, SHORT_KEYS + 6, 16, requires_grad=True)
    for q, k in ((query, keys), (query, query), (query, many_keys)):
        outputs = []
        for module in (reference, fast):
            module.zero_grad()
            out = module(q, k, k, need_weights=False)[0]
            (out * torch.arange(16.0)).sum().backward()
            outputs.append((out.detach(), module.in_proj_weight.grad.clone()))
        assert torch.allclose(outputs[0][0], outputs[1][0], atol=1e-6)
        assert torch.allclose(outputs[0][1], outputs[1][1], atol=1e-5)
    mask = torch.zeros(3, 7, dtype=torch.bool)
    mask[:, 5:] = True
    masked = fast(query, keys, keys, key_padding_mask=mask, need_weights=False)[0]
    assert torch.allclose(masked, reference(query, keys, keys, key_padding_mask=mask, need_weights=False)[0], atol=1e-6)
    assert not torch.allclose(masked, fast(query, keys, keys, need_weights=False)[0], atol=1e-3)


def test_attention_over_distinct_keys_equals_attention_over_every_copy():
    """``FastAttention.forward_distinct``: each frame's distinct keys once, log(copies) on their
    logits, frames batched by count in ``FRAME_BUCKET`` steps, gives the attention over every tiled
    copy: outputs and the gradients of the queries, the keys and the projections (frames of 1 to
    all 96 points distinct, in several buckets, out of order)."""
    from livehps.models.layers import FRAME_BUCKET, distinct_points, fast_attention

    torch.manual_seed(0)
    n_points, counts = 96, torch.tensor([96, 1, 40, FRAME_BUCKET, FRAME_BUCKET + 1, 7, 64, 3])
    base = torch.randn(len(counts), n_points, 3, dtype=torch.float64)
    frames = torch.gather(base, 1, (torch.arange(n_points) % counts[:, None])[..., None].expand(-1, -1, 3))
    distinct = distinct_points(frames)
    assert torch.equal(torch.bincount(distinct.frame), counts)
    attention = fast_attention(torch.nn.Sequential(torch.nn.MultiheadAttention(16, 4, batch_first=True)))[0].double()
    embed = torch.nn.Linear(3, 16).double()
    queries = torch.randn(len(counts), 5, 16, dtype=torch.float64, requires_grad=True)
    results = []
    for packed in (True, False):
        attention.zero_grad(), embed.zero_grad()
        queries.grad = None
        key_rows = embed(frames.reshape(-1, 3).index_select(0, distinct.index))
        if packed:
            out = attention.forward_distinct(queries, key_rows, distinct)
        else:
            keys = key_rows.index_select(0, distinct.inverse).view(len(counts), n_points, 16)
            out = attention(queries, keys, keys, need_weights=False)[0]
        (out * torch.arange(16.0, dtype=torch.float64)).sin().sum().backward()
        grads = [queries.grad, embed.weight.grad, attention.in_proj_weight.grad, attention.out_proj.weight.grad]
        results.append((out.detach(), [grad.clone() for grad in grads]))
    (out, grads), (out_all, grads_all) = results
    assert torch.allclose(out, out_all, atol=1e-12)
    for grad, grad_all in zip(grads, grads_all, strict=True):
        assert torch.allclose(grad, grad_all, atol=1e-11)
    assert (out[1] - out_all[0]).abs().max() > 1e-3  # the frames are not alike: order matters


FAULTS = """
import resource, sys, torch
from livehps.models.layers import PointNet
from livehps.runtime import keep_freed_memory
torch.set_num_threads(1)
if sys.argv[1] == "keep":
    assert keep_freed_memory()
net, points = PointNet((32, 64), 128), torch.randn(256, 256, 3)
faults = []
for _ in range(8):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    features, pooled = net(points)
    (features.sum() + pooled.sum()).backward()
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(sum(faults[2:]))
"""


def test_freed_memory_stays_in_the_heap():
    """With ``keep_freed_memory`` (glibc) a training step's activations reuse the heap instead of
    fresh page-faulted mappings: steps 3-8 of a PointNet forward and backward fault far less."""
    counts = {}
    for mode in ("keep", "default"):
        result = subprocess.run([sys.executable, "-c", FAULTS, mode], capture_output=True, text=True, check=True)
        counts[mode] = int(result.stdout.split()[-1])
    assert counts["keep"] < 0.25 * counts["default"], counts


@pytest.mark.parametrize("mode", ["kpo", "short"])
def test_pose_optimizer_equals_eq10_evaluated_candidate_by_candidate(mode):
    """The KPO's folded computation (no candidate tensor, no per-candidate second layer) against
    Eq. 10 written out: every candidate X(t_i) + sum_{t_i <= s < t_j} K(s) keyed by the candidate MLP
    on [candidate - own, (t_i - t_j) / L], softmax-weighed against the frame's query."""
    from livehps.models.livehps_pp import PoseOptimizer

    torch.manual_seed(3)
    config = ModelConfig(attention_dim=16, kpo_window=2, optimizer=mode)
    kpo = PoseOptimizer(config).double()
    torch.nn.init.normal_(kpo.correction[-1].weight, std=0.1)  # zero at initialisation: make it count
    batch, length, tokens = 2, 6, 25
    positions = torch.randn(batch, length, tokens, 3, dtype=torch.float64)
    velocities = 0.1 * torch.randn_like(positions)
    feature = torch.randn(batch, length, config.feature_dim, dtype=torch.float64)
    ref = torch.randn(batch, length, 3, dtype=torch.float64)
    with torch.no_grad():
        fast = kpo(positions, velocities, feature, ref)
        mask = kpo.candidate_mask(length, "cpu")
        query = kpo.query(torch.cat([positions - ref[:, :, None], feature[:, :, None].expand(-1, -1, tokens, -1)], -1))
        query = query + kpo.token[:tokens]
        direct = torch.empty_like(positions)
        for j in range(length):
            sources = [i for i in range(length) if mask[j, i]]
            candidates = torch.stack([positions[:, i] + (velocities[:, i:j].sum(1) if i < j else
                                      -velocities[:, j:i].sum(1)) for i in sources], 2)  # (B, 25, S, 3)  # fmt: skip
            steps = torch.tensor([(i - j) / length for i in sources], dtype=torch.float64)
            own = positions[:, j][:, :, None]
            step_input = steps[None, None, :, None].expand(batch, tokens, -1, 1)
            keys = kpo.candidate(torch.cat([candidates - own, step_input], -1))
            weights = ((keys @ query[:, j][..., None])[..., 0] / keys.shape[-1] ** 0.5).softmax(-1)[..., None]
            context = (weights * keys).sum(2)
            direct[:, j] = (weights * candidates).sum(2) + kpo.correction(torch.cat([query[:, j], context], -1))
    assert (fast - direct).abs().max() < 1e-10
    # and it moves the positions: the check is not of an identity
    assert (direct - positions).abs().mean() > 1e-2


def test_every_shipped_train_config_loads_with_its_model_and_stages():
    """A typo in a shipped schedule (a module, a loss group, a model name, a field) fails here, not
    half an hour into a run."""
    from types import SimpleNamespace

    from livehps.config import CONFIG_ROOT
    from livehps.models.registry import _REGISTRY
    from livehps.train.loop import check_stages, train_config
    from livehps.train.segmenter import segmenter_train_config

    names = sorted(path.stem for path in (CONFIG_ROOT / "train").glob("*.yaml"))
    assert "default-wide-mirror-finetune" in names and len(names) > 20
    for name in names:
        if name.startswith("segmenter"):
            assert segmenter_train_config(name).steps > 0, name
            continue
        config = train_config(name)
        model = model_config(config.model, config.model_overrides, config.architecture)
        assert model.window > 0 and config.stages, name
        check_stages(SimpleNamespace(trainable=_REGISTRY[config.architecture].trainable), config.stages,
                     config.architecture)  # fmt: skip
    broken = train_config("default-wide-mirror-finetune")
    broken.stages[0].train = ["tracker", "optimiser"]
    with pytest.raises(ValueError, match="optimiser"):
        check_stages(SimpleNamespace(trainable=_REGISTRY["livehps++"].trainable), broken.stages, "livehps++")
