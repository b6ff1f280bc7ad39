"""The human segmenter ahead of the network: labels, training, resume, and its place in capture/eval."""

from dataclasses import replace

import numpy as np
import pytest
import torch
import yaml

from livehps.config import from_dict
from livehps.lidar.raycast import HUMAN
from livehps.lidar.sensor import load_sensor
from livehps.models.segmenter import HumanSegmenter, SegmenterConfig, keep_human, load_segmenter
from livehps.motion.procedural import locomotion
from livehps.scene.config import SynthConfig
from livehps.synth.compose import generate_sequence
from livehps.synth.storage import SynthSplit, merge_split, part_path, write_part
from livehps.train.segmenter import SegmenterTrainConfig, labelled_frames, segmentation_scores, train_segmenter


@pytest.fixture(scope="module")
def split_path(tmp_path_factory, body):
    """Two 32-frame sequences (the shipped model's window) of a walker with boxes beside and a passer-by."""
    folder = tmp_path_factory.mktemp("segmenter_data")
    config = from_dict(SynthConfig, {"frames_per_sequence": 32, "distance_m": [6.0, 8.0],
                                     "static": {"count": [2, 2], "near_m": [0.3, 0.6]},
                                     "dynamic": {"count": [1, 1], "pass_m": [0.3, 0.6]}})  # fmt: skip
    clips = [locomotion(0, body, seconds=4)]
    for index in range(2):
        arrays = generate_sequence(config, load_sensor("os1-128"), body, clips, (0, 0, index))
        write_part(part_path(folder, "train", index), arrays)
    return merge_split(folder, "train", [0, 1])


def test_keep_human_rebuilds_the_inputs_from_the_kept_points():
    rng = np.random.default_rng(0)
    human = rng.normal(size=(10, 3)) * 0.3 + [5.0, 2.0, 1.0]
    noise = rng.normal(size=(5, 3)) * 0.2 + [6.0, 2.0, 0.5]
    world = np.concatenate([human, noise])
    n = 32
    tiled = world[np.resize(np.arange(15), n)]  # a sparse frame: its 15 points tiled to 32
    loc = np.stack([tiled.mean(0)] * 3)
    points = np.stack([tiled - loc[0]] * 3).astype(np.float32)
    probability = np.zeros((3, n))
    probability[:2, np.resize(np.arange(15), n) < 10] = 0.9  # frames 0 and 1: the human points
    out_points, out_loc, valid, kept = keep_human(points, loc, np.ones(3, bool), probability, 0.5)
    assert kept.tolist() == [10, 10, 0] and valid.tolist() == [True, True, False]
    resampled = human[np.resize(np.arange(10), n)]  # the 10 kept points tiled to 32, as preprocess tiles
    np.testing.assert_allclose(out_loc[0], resampled.mean(0), atol=1e-5)
    np.testing.assert_allclose(out_points[0] + out_loc[0], resampled, atol=1e-5)
    np.testing.assert_allclose(out_loc[2], out_loc[1])  # the emptied frame holds its neighbour's Loc
    assert not out_points[2].any()


def test_labelled_frames_rebuild_the_stored_inputs_with_their_labels(split_path):
    data = labelled_frames([str(split_path)])
    split = SynthSplit(split_path)
    stored = split.window(0, 0, split.sequence_length(0), ("points", "loc", "n_points", "n_human"))
    length = split.sequence_length(0)
    np.testing.assert_array_equal(data.points[:length], stored["points"])
    np.testing.assert_allclose(data.loc[:length], stored["loc"], atol=1e-5)
    assert data.starts.tolist() == [0, 32] and data.lengths.tolist() == [32, 32]
    for frame in range(length):  # a frame with at most 256 raw points holds each of them, tiled
        if 0 < stored["n_points"][frame] <= 256:
            distinct = data.human[frame, : stored["n_points"][frame]]
            assert distinct.sum() == stored["n_human"][frame]
    _, labels, _ = split.raw_frame(0, 0)
    assert 0 < (labels == HUMAN).mean() < 1  # the scene holds objects: there is something to learn


def _config(tmp_path, split_path, steps):
    model = tmp_path / "segmenter-tiny.yaml"
    model.write_text(yaml.safe_dump({"point_dims": [16, 32], "feature_dim": 32, "trajectory_dim": 8, "hidden": 16,
                                     "head_dim": 16, "window": 8}))  # fmt: skip
    return SegmenterTrainConfig(model=str(model), train_data=[str(split_path)], batch_size=4, steps=steps,
                                lr=5e-3, warmup_steps=5, val_every=1000, checkpoint_every=10, threads=1)  # fmt: skip


def test_segmenter_learns_which_points_are_human_and_resumes_exactly(tmp_path, split_path):
    config = _config(tmp_path, split_path, steps=80)
    train_segmenter(config, tmp_path / "whole", progress=False)
    whole = load_segmenter(tmp_path / "whole" / "segmenter.pt")
    data = labelled_frames([str(split_path)])
    scores = segmentation_scores(whole, data)
    human_share = data.human[data.valid].mean()
    # keeping every point scores IoU = the human share; the segmenter must do clearly better
    assert scores["iou"] > human_share + 0.05 and scores["noise_kept"] < 0.5 and scores["recall"] > 0.9
    train_segmenter(config, tmp_path / "cut", progress=False, stop_after=20)  # killed after step 20 ...
    train_segmenter(config, tmp_path / "cut", resume=True, progress=False)  # ... resumed
    resumed = load_segmenter(tmp_path / "cut" / "segmenter.pt")
    for key, value in whole.state_dict().items():
        assert torch.equal(value, resumed.state_dict()[key]), key


def test_a_segmenter_run_can_start_from_trained_weights(tmp_path, split_path):
    first = _config(tmp_path, split_path, steps=20)
    train_segmenter(first, tmp_path / "first", progress=False)
    trained = load_segmenter(tmp_path / "first" / "segmenter.pt")
    # zero further steps from the trained weights writes them back unchanged
    train_segmenter(replace(first, steps=0, init=str(tmp_path / "first" / "segmenter.pt")), tmp_path / "again",
                    progress=False)  # fmt: skip
    again = load_segmenter(tmp_path / "again" / "segmenter.pt")
    for key, value in trained.state_dict().items():
        assert torch.equal(value, again.state_dict()[key]), key
    with pytest.raises(ValueError, match="another config"):  # the shipped one is another size
        train_segmenter(replace(first, steps=0, init="shipped"), tmp_path / "mismatch", progress=False)


def _constant_segmenter(logit: float) -> HumanSegmenter:
    segmenter = HumanSegmenter(SegmenterConfig(point_dims=(8,), feature_dim=8, trajectory_dim=4, hidden=4,
                                               head_dim=4))  # fmt: skip
    torch.nn.init.zeros_(segmenter.logit.weight)
    torch.nn.init.constant_(segmenter.logit.bias, logit)
    return segmenter.eval()


def test_a_segmenter_that_keeps_every_point_changes_nothing_and_one_that_drops_some_is_reported(split_path):
    from livehps.capture import load_model
    from livehps.capture.io import PointSequence
    from livehps.capture.pipeline import capture_sequence
    from livehps.eval.evaluate import predict_sequence

    # the network path (--refine's nearest-vertex fit is piecewise: resampled inputs may switch a match)
    model = load_model(segment=False, refine=False)
    split = SynthSplit(split_path)
    plain = predict_sequence(model, split, 0)
    model.use_segmenter(_constant_segmenter(20.0))
    kept = predict_sequence(model, split, 0)
    for key in ("poses", "trans", "betas"):
        np.testing.assert_allclose(kept[key], plain[key], atol=1e-4)
    frames = [split.raw_frame(0, frame)[0].astype(np.float64) for frame in range(split.sequence_length(0))]
    sequence = PointSequence(frames, np.arange(len(frames)) / 10.0, [f"frame {k}" for k in range(len(frames))], 10.0)
    with_all = capture_sequence(model, sequence)
    assert any("segmenter: 0.0 % of the sampled points" in note for note in with_all.notes)
    model.use_segmenter(None)
    without = capture_sequence(model, sequence)
    np.testing.assert_allclose(with_all.joints, without.joints, atol=1e-4)
    model.use_segmenter(_constant_segmenter(-20.0))  # judges nothing human: every frame emptied, still posed
    dropped = capture_sequence(model, sequence)
    assert any(f"{len(frames)} frame(s) left without a human point" in note for note in dropped.notes)
    assert np.isfinite(dropped.joints).all() and len(dropped.joints) == len(frames)


def test_training_windows_take_the_segmented_inputs(split_path):
    from livehps.train.data import WindowDataset

    plain = WindowDataset([str(split_path)], window=8)
    kept = WindowDataset([str(split_path)], window=8, segmenter=_constant_segmenter(20.0))
    np.testing.assert_allclose(kept.arrays[0]["points"], plain.arrays[0]["points"], atol=1e-5)
    np.testing.assert_allclose(kept.arrays[0]["loc"], plain.arrays[0]["loc"], atol=1e-5)
    np.testing.assert_array_equal(kept.arrays[0]["human_points"], plain.arrays[0]["human_points"])  # targets kept
    with pytest.raises(ValueError, match="no window of 8 frames holds a point"):  # a segmenter that keeps nothing
        WindowDataset([str(split_path)], window=8, segmenter=_constant_segmenter(-20.0))


def test_the_shipped_segmenter_keeps_the_person_and_drops_most_of_the_rest(split_path):
    from livehps.capture import load_model

    assert load_model().segmenter is not None  # on by default in capture, stream and eval
    data = labelled_frames([str(split_path)])
    scores = segmentation_scores(load_segmenter(), data)
    human_share = data.human[data.valid].mean()
    # measured 2026-12-18 (the third segmenter): precision 0.98, recall 0.98, 6 % of the rest kept on noisemotion/val
    assert scores["recall"] > 0.9 and scores["noise_kept"] < 0.4 and scores["iou"] > human_share + 0.05


def test_motion_features_tell_what_stands_still_from_what_moves():
    """``frame_motion``: a wall sampled anew each frame (its points shuffled, the crop's centre
    moving with the person) is a sample spacing from itself in the neighbouring frames; points that
    moved 10 cm score 10 cm; the window's ends borrow their one neighbour; a single frame gets 0."""
    from livehps.models.segmenter import MOTION_CLAMP_M, frame_motion

    rng = np.random.default_rng(0)
    wall = np.stack([np.full(64, 3.0), rng.uniform(-1, 1, 64), rng.uniform(0, 2, 64)], -1)  # x = 3 m
    walker = np.stack([np.zeros(64), rng.uniform(-0.2, 0.2, 64), rng.uniform(0, 1.8, 64)], -1)
    frames, locs = [], []
    for t in range(4):
        world = np.concatenate([wall[rng.permutation(64)], walker + [0.1 * t, 0.0, 0.0]])
        locs.append(world.mean(0))
        frames.append(world - locs[-1])
    points = torch.as_tensor(np.stack(frames)[None], dtype=torch.float32)
    loc = torch.as_tensor(np.stack(locs)[None], dtype=torch.float32)
    metres = frame_motion(points, loc)[0] * MOTION_CLAMP_M  # (4, 128, 2)
    assert metres[:, :64].abs().max() < 1e-3  # the wall: the same points, in another order
    # the walker moved 10 cm along x each frame; its nearest earlier point is at most 10 cm away
    assert 0.02 < metres[1:, 64:, 0].mean() <= 0.1 + 1e-3
    assert torch.equal(metres[0, :, 0], metres[0, :, 1]) and torch.equal(metres[-1, :, 0], metres[-1, :, 1])
    assert frame_motion(points[:, :1], loc[:, :1]).abs().max() == 0
    far = frame_motion(points, loc + torch.arange(4.0)[None, :, None] * 5)
    assert torch.allclose(far, torch.ones_like(far))  # 5 m a frame: everything moved, clamped to 1


def test_a_segmenter_with_motion_features_streams_the_newest_frame_as_the_whole_window_does():
    """The streaming fast path (``frames``) gives the newest frame the logits of the whole-window run."""
    segmenter = HumanSegmenter(SegmenterConfig(point_dims=(8, 16), feature_dim=16, trajectory_dim=4, hidden=8,
                                               head_dim=8, window=8, motion_features=True)).eval()  # fmt: skip
    generator = torch.Generator().manual_seed(0)
    points = torch.randn(2, 8, 32, 3, generator=generator) * 0.3
    loc = torch.randn(2, 8, 3, generator=generator)
    with torch.no_grad():
        whole = segmenter(points, loc)
        newest = segmenter(points, loc, frames=slice(-1, None))
    assert newest.shape == (2, 1, 32) and torch.allclose(newest, whole[:, -1:], atol=1e-6)
    assert segmenter.pointnet.point_layers[0][0].weight.shape[1] == 5  # xyz + the two distances


def _small_motion_segmenter() -> HumanSegmenter:
    torch.manual_seed(0)
    segmenter = HumanSegmenter(SegmenterConfig(point_dims=(8, 16), feature_dim=16, trajectory_dim=4, hidden=8,
                                               head_dim=8, window=8, motion_features=True))  # fmt: skip
    with torch.no_grad():  # BatchNorm statistics that are not the identity, so folding them matters
        for module in segmenter.modules():
            if isinstance(module, torch.nn.BatchNorm1d):
                module.running_mean.uniform_(-0.5, 0.5)
                module.running_var.uniform_(0.5, 2.0)
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.2, 0.2)
    return segmenter


@pytest.mark.parametrize("training", [True, False])
def test_the_segmenter_head_equals_its_layer_on_the_concatenated_features(training):
    """``head_hidden`` splits the head's Linear into a per-point and a per-frame product; it must give
    what Linear + BatchNorm + ReLU give on [point feature, context] repeated for every point."""
    segmenter = _small_motion_segmenter().train(training)
    per_point = torch.randn(2, 8, 32, 16)
    context = torch.randn(2, 8, 16)
    joined = torch.cat([per_point, context[:, :, None].expand(-1, -1, 32, -1)], -1)
    expected = segmenter.head(joined.reshape(-1, 32)).view(2, 8, 32, -1)
    torch.testing.assert_close(segmenter.head_hidden(per_point, context), expected, atol=1e-5, rtol=1e-5)
    with torch.no_grad():  # inference: the per-point product through oneDNN's fused linear
        torch.testing.assert_close(segmenter.head_hidden(per_point, context), expected, atol=1e-5, rtol=1e-5)


def test_human_probability_with_each_frame_pair_once_equals_window_by_window():
    """``human_probability`` computes every frame pair's distances once for the sequence; each
    window's motion features (its ends borrowing their one neighbour) must equal ``frame_motion``
    of that window alone, so the probabilities equal the per-window network's."""
    from livehps.models.segmenter import human_probability
    from livehps.models.windowing import window_starts, window_weights

    segmenter = _small_motion_segmenter().eval()
    rng = np.random.default_rng(1)
    n_frames = 21  # windows at 0, 4, 8, 12 and 13: the last overlaps unevenly
    loc = np.cumsum(rng.normal(scale=0.05, size=(n_frames, 3)), 0) + [6.0, 1.0, 0.9]
    points = (rng.normal(size=(n_frames, 32, 3)) * 0.3).astype(np.float32)
    starts = window_starts(n_frames, 8, 4)
    weight = window_weights(8)
    total, weight_sum = np.zeros((n_frames, 32)), np.zeros(n_frames)
    with torch.no_grad():
        for start in starts:
            logits = segmenter(torch.as_tensor(points[None, start : start + 8]),
                               torch.as_tensor(loc[None, start : start + 8], dtype=torch.float32))  # fmt: skip
            total[start : start + 8] += weight[:, None] * torch.sigmoid(logits[0]).double().numpy()
            weight_sum[start : start + 8] += weight
    np.testing.assert_allclose(human_probability(segmenter, points, loc, batch=3), total / weight_sum[:, None],
                               atol=1e-6)  # fmt: skip


def test_first_occurrences_marks_what_np_unique_keeps_in_every_frame():
    from livehps.models.segmenter import first_occurrences

    rng = np.random.default_rng(2)
    frames = []
    for count in (1, 5, 31, 32, 40):
        base = rng.normal(size=(count, 3)).astype(np.float32)
        base[rng.integers(0, count, 2)] = base[0]  # repeated positions inside a frame
        frames.append(base[np.resize(np.arange(count), 32)])  # tiled as preprocess tiles
    points = np.stack(frames)
    points[4, 7] = points[3, 0]  # the same position in two frames: distinct per frame
    mask = first_occurrences(points)
    for frame, row in enumerate(points):
        _, first = np.unique(row, axis=0, return_index=True)
        assert np.flatnonzero(mask[frame]).tolist() == sorted(first.tolist())


def test_bone_distances_are_each_points_distance_to_its_nearest_bone():
    from livehps.body.skeleton import PARENTS
    from livehps.models.segmenter import GATE_CHUNK, bone_distances

    rng = np.random.default_rng(3)
    n_frames = GATE_CHUNK + 6  # two chunks
    joints = rng.normal(size=(n_frames, 24, 3))
    joints[:5, 7] = joints[:5, PARENTS[7]]  # zero-length bones: the distance to their point
    points = rng.normal(size=(n_frames, 9, 3)) * 2
    expected = np.full(points.shape[:2], np.inf)
    for t in range(n_frames):
        for j in range(1, 24):
            a, b = joints[t, PARENTS[j]], joints[t, j]
            for p in range(points.shape[1]):  # the segment sampled every 1/2000 of its length
                along = np.linspace(0, 1, 2001)[:, None]
                nearest = np.linalg.norm(a + along * (b - a) - points[t, p], axis=1).min()
                expected[t, p] = min(expected[t, p], nearest)
    got = bone_distances(joints, points)
    assert np.all(got <= expected + 1e-12)  # the exact distance never exceeds a sampled one
    np.testing.assert_allclose(got, expected, atol=3e-3)


def test_the_body_gate_drops_unsure_points_far_from_the_networks_body_and_keeps_sure_ones(split_path):
    from livehps.capture import load_model
    from livehps.capture.io import PointSequence
    from livehps.capture.pipeline import capture_sequence
    from livehps.models.segmenter import BodyGate, gate_by_body, human_probability, segment_for_model, segment_sequence
    from livehps.preprocess import fill_missing_loc

    model = load_model(refine=False, mirror=False)
    assert model.gate is None  # off by default (docs/model.md "The body gate")
    split = SynthSplit(split_path)
    window = split.window(0, 0, split.sequence_length(0), ("points", "loc", "valid"))
    points, valid = window["points"].copy(), window["valid"]
    loc = fill_missing_loc(window["loc"], valid)
    probability = human_probability(model.segmenter, points, loc)
    # 8 points per frame planted 3.5 m from the frame's centre: 4 the segmenter is unsure of, 4 it is sure of
    points[:, -8:] = np.array([3.5, 0.0, 0.0], dtype=np.float32) + 0.05 * np.arange(24, dtype=np.float32).reshape(8, 3)
    probability[:, -8:-4], probability[:, -4:] = 0.6, 0.95
    gated = gate_by_body(model, points, loc, valid, probability, BodyGate())
    assert np.all(gated[:, -8:-4] == 0.0)  # far from every bone, unsure: dropped
    assert np.all(gated[:, -4:] == 0.95)  # sure: kept wherever the body is
    assert np.all((gated == probability) | (gated == 0.0))  # the gate only drops
    kept_before = (probability[:, :-8] >= 0.5).sum()  # the person's points: the body stands on them
    kept_after = (gated[:, :-8] >= 0.5).sum()
    assert kept_after >= 0.9 * kept_before, (kept_after, kept_before)
    # segment_for_model: the plain segmentation without a gate, the gated one with it
    model.gate = None
    for plain, via_model in zip(segment_sequence(model.segmenter, points, loc, valid),
                                segment_for_model(model, points, loc, valid), strict=True):  # fmt: skip
        np.testing.assert_array_equal(plain, via_model)
    model.gate = BodyGate()
    with_gate = segment_for_model(model, points, loc, valid)
    assert with_gate[3].sum() < segment_sequence(model.segmenter, points, loc, valid)[3].sum()
    # capture's note says who judged the points
    frames = [split.raw_frame(0, frame)[0].astype(np.float64) for frame in range(split.sequence_length(0))]
    sequence = PointSequence(frames, np.arange(len(frames)) / 10.0, [f"frame {k}" for k in range(len(frames))], 10.0)
    assert any(note.startswith("segmenter and body gate: ") for note in capture_sequence(model, sequence).notes)


def test_the_segmentation_loss_weights_non_human_points():
    import torch.nn.functional as F

    from livehps.train.segmenter import segmentation_loss

    generator = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 3, 5, generator=generator)
    human = torch.rand(2, 3, 5, generator=generator) > 0.5
    valid = torch.tensor([[True, False, True], [True, True, True]])
    plain = F.binary_cross_entropy_with_logits(logits, human.float(), reduction="none")[valid]
    assert torch.isclose(segmentation_loss(logits, human, valid), plain.mean())
    weighted = plain * torch.where(human[valid], 1.0, 3.0)
    assert torch.isclose(segmentation_loss(logits, human, valid, 3.0), weighted.mean())
    assert segmentation_loss(logits, human, valid, 3.0) > segmentation_loss(logits, human, valid)
