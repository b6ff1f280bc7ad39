"""Baselines (LiveHPS, LiDARCap) train through the same loop; the eval report is reproducible."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from livehps.body import BodyModel
from livehps.cli import app
from livehps.config import from_dict
from livehps.lidar.sensor import load_sensor
from livehps.models import available_models, build_model
from livehps.models.baselines import farthest_point_indices, skeleton_adjacency
from livehps.motion.procedural import locomotion, random_joint_motion
from livehps.scene.config import SynthConfig
from livehps.synth.compose import generate_sequence
from livehps.synth.storage import merge_split, part_path, write_part
from livehps.train.config import Stage, TrainConfig
from livehps.train.loop import model_config, save_model, train

BASELINES = [("livehps", "livehps-small", "livehps-paper"), ("lidarcap", "lidarcap-small", "lidarcap-paper")]


@pytest.fixture(scope="module")
def body_b() -> BodyModel:
    return BodyModel()


@pytest.fixture(scope="module")
def split_path(body_b, tmp_path_factory):
    """A tiny synthesised split: 3 sequences of 16 frames (a walk and in-place motion, objects)."""
    out = tmp_path_factory.mktemp("split")
    config = from_dict(SynthConfig, {"frames_per_sequence": 16, "distance_m": [6.0, 9.0],
                                     "static": {"count": [1, 1]}, "dynamic": {"count": [0, 0]}})  # fmt: skip
    clips = [locomotion(0, body_b, seconds=4), random_joint_motion(1, body_b, seconds=4)]
    for index in range(3):
        record = generate_sequence(config, load_sensor("os1-128"), body_b, clips, (0, 0, index))
        write_part(part_path(out, "test", index), record)
    return merge_split(out, "test", [0, 1, 2])


def test_registry_lists_every_model():
    assert {"livehps++", "livehps", "lidarcap"} <= set(available_models())


@pytest.mark.parametrize("architecture", ["livehps++", "livehps", "lidarcap", "lip"])
def test_every_model_returns_the_typed_output(body_b, architecture):
    """The model contract (``models/head.ModelOutput``): every key a forward returns is declared,
    every required key is there with the documented shape, and ``infer`` gives ``Inference``."""
    from typing import get_type_hints

    from livehps.models.head import Inference, ModelOutput

    small = {"livehps++": "small"}.get(architecture, f"{architecture}-small")
    model = build_model(architecture, model_config(small, {"window": 8}, architecture), body=body_b).eval()
    points, loc = torch.randn(2, 8, 256, 3) * 0.3, torch.randn(2, 8, 3) + torch.tensor([6.0, 0.0, 0.0])
    inputs = {"imu": torch.randn(2, 8, 4, 12)} if model.uses_imu else {}
    with torch.no_grad():
        out = model(points, loc, **inputs)
    declared = set(get_type_hints(ModelOutput))
    assert set(out) <= declared, set(out) - declared
    assert ModelOutput.__required_keys__ <= set(out), ModelOutput.__required_keys__ - set(out)
    shapes = {"joints_tbt": (2, 8, 24, 3), "joints_kpo": (2, 8, 24, 3), "translation_kpo": (2, 8, 3),
              "offset_kpo": (2, 8, 3), "rot6d": (2, 8, 24, 6), "rotmat": (2, 8, 24, 3, 3), "betas": (2, 10),
              "smpl_trans": (2, 8, 3), "smpl_joints": (2, 8, 24, 3)}  # fmt: skip
    assert {key: tuple(out[key].shape) for key in shapes} == shapes
    assert torch.allclose(out["offset_kpo"], loc - out["translation_kpo"], atol=1e-5)
    assert set(model.infer(points, loc, **inputs)) == set(get_type_hints(Inference))


@pytest.mark.parametrize(("architecture", "small", "paper"), BASELINES)
def test_baseline_shapes_and_paper_sizes(body_b, architecture, small, paper):
    model = build_model(architecture, model_config(small, {}, architecture), body=body_b).eval()
    points, loc = torch.randn(2, 8, 256, 3) * 0.3, torch.randn(2, 8, 3)
    out = model.infer(points, loc)
    assert out["pose_axis_angle"].shape == (2, 8, 24, 3) and out["betas"].shape == (2, 10)
    assert out["joints"].shape == (2, 8, 24, 3) and out["trans"].shape == (2, 8, 3)
    big = build_model(architecture, model_config(paper, {}, architecture), body=body_b)
    n_params = sum(p.numel() for p in big.parameters())
    assert n_params > 30e6  # the published widths (1024-d features)


def test_livehps_partial_forward_stops_where_a_stage_stops(body_b):
    """A LiveHPS training stage runs only what its losses read (``until``, as LiveHPS++): the same
    numbers as the whole forward, and nothing past the module it stops at."""
    model = build_model("livehps", model_config("livehps-small", {"window": 8}, "livehps"), body=body_b).eval()
    points, loc = torch.randn(2, 8, 256, 3) * 0.3, torch.randn(2, 8, 3) + torch.tensor([6.0, 0.0, 0.0])
    with torch.no_grad():
        whole = model(points, loc)
        tracker, refined = model(points, loc, until="tbt"), model(points, loc, until="kpo")
    assert model.partial_forward and "joints_kpo" not in tracker and "rot6d" not in refined
    assert torch.equal(tracker["joints_tbt"], whole["joints_tbt"])
    assert torch.equal(refined["joints_kpo"], whole["joints_kpo"])
    assert torch.equal(refined["translation_kpo"], whole["translation_kpo"])


def test_lidarcap_has_no_translation_branch(body_b):
    """LiDARCap's pelvis is the point mean (the 'Average' translation) and its shape the mean."""
    model = build_model("lidarcap", model_config("lidarcap-small", {}, "lidarcap"), body=body_b).eval()
    loc = torch.randn(1, 8, 3)
    out = model(torch.randn(1, 8, 256, 3) * 0.3, loc)
    assert torch.allclose(out["translation_kpo"], loc) and torch.count_nonzero(out["betas"]) == 0


def test_pointnet2_building_blocks():
    points = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [0.1, 0, 0], [5, 0, 0]]])
    assert farthest_point_indices(points, 3).tolist() == [[0, 3, 1]]
    adjacency = skeleton_adjacency()
    assert torch.allclose(adjacency, adjacency.T) and adjacency[0, 3] > 0 and adjacency[0, 4] == 0


@pytest.mark.parametrize(("architecture", "small", "paper"), BASELINES)
def test_baseline_loss_falls_on_a_tiny_split(tmp_path, split_path, body_b, architecture, small, paper):
    stages = [Stage("all", 40, ["tbt", "kpo", "smpl"], ["tracker", "optimizer", "translation", "rotation", "shape"],
                    lr=3e-3)]  # fmt: skip
    config = TrainConfig(model=small, architecture=architecture, train_data=[str(split_path)],
                         model_overrides={"window": 8}, batch_size=4, stages=stages, warmup_steps=2,
                         checkpoint_every=1000, threads=1)  # fmt: skip
    torch.manual_seed(0)
    first = train(config, tmp_path / "a", body=body_b, progress=False, stop_after=1)
    last = train(config, tmp_path / "b", body=body_b, progress=False)
    assert last["smpl_joints"] < 0.5 * first["smpl_joints"], (first, last)
    # 0.6, not 0.5: LiDARCap's 40-step drop is 0.47-0.53x depending on the BLAS thread pool (measured
    # with the code before and after this change alike); an untrained or broken loop stays near 1x
    assert last["tbt_joints"] < 0.6 * first["tbt_joints"]


def test_eval_report_is_bit_reproducible(tmp_path, split_path, body_b):
    """Two runs of `livehps eval` on two methods give identical tables and JSON."""
    checkpoints = []
    for architecture, small, _ in [("livehps++", "small", None), *BASELINES[:1]]:
        torch.manual_seed(1)
        model = build_model(architecture, model_config(small, {"window": 16}, architecture), body=body_b)
        checkpoints.append(f"{architecture}={save_model(tmp_path / f'{architecture}.pt', model, architecture, body_b)}")
    outputs = []
    for run in ("one", "two"):
        result = CliRunner().invoke(app, ["eval", "--checkpoint", ",".join(checkpoints), "--data", str(split_path),
                                          "--out", str(tmp_path / run)])  # fmt: skip
        assert result.exit_code == 0, result.output
        outputs.append(((tmp_path / run / "results.json").read_bytes(), (tmp_path / run / "table.md").read_text()))
    assert outputs[0] == outputs[1]
    report = json.loads(outputs[0][0])
    assert set(report) == {"livehps++", "livehps"}
    rows = report["livehps"][f"{split_path.parent.name}/test"]["sequences"]
    assert len(rows) == 3 and all(np.isfinite(r["j_err_pst"]) and r["j_err_pst"] > 0 for r in rows)
    for name in ("bev_", "error_vs_noise.png", "error_vs_distance.png", "table.csv"):
        assert any(p.name.startswith(name) for p in (tmp_path / "one").iterdir())


def test_ablate_trains_and_tables_each_variant(tmp_path, split_path):
    """Three variants at a tiny equal budget; the table has their rows, the dropped stage's steps
    move to fine-tuning, the variants compute different things, a translation head is trained;
    the window study reuses a run whose config it repeats."""
    from livehps.train.ablate import variant_config

    config = {"model": "small", "batch_size": 2, "warmup_steps": 1, "checkpoint_every": 100,
              "validate_every": 1000, "threads": 1, "model_overrides": {"window": 16},
              "stages": [{"name": "guidance", "steps": 2, "losses": ["guidance"], "train": ["guidance"]},
                         {"name": "nvp_kpo", "steps": 2, "losses": ["nvp", "kpo"],
                          "train": ["velocity", "optimizer", "translation"]},
                         {"name": "all", "steps": 2, "losses": ["distill", "tbt", "nvp", "kpo", "smpl"],
                          "train": ["tracker", "velocity", "optimizer", "translation", "rotation", "shape"]}],
              }  # fmt: skip
    import yaml

    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(config))
    from livehps.train.loop import train_config

    base = train_config(str(tmp_path / "tiny.yaml"))
    no_kpo = variant_config(base, {"optimizer": "none"})
    assert [s.name for s in no_kpo.stages] == ["guidance", "all"] and no_kpo.stages[-1].steps == 4
    assert no_kpo.stages[-1].losses == ["distill", "tbt", "smpl"]
    result = CliRunner().invoke(app, ["ablate", "--out", str(tmp_path / "abl"), "--data", str(split_path),
                                      "--test", str(split_path), "--config", str(tmp_path / "tiny.yaml"),
                                      "--variants", "full,w/o NVP+KPO,LiveHPS translation",
                                      "--window-sizes", "32"])  # fmt: skip
    assert result.exit_code == 0, result.output
    table = (tmp_path / "abl" / "ablation.md").read_text()
    assert "| full |" in table and "| w/o NVP+KPO |" in table
    summaries = json.loads((tmp_path / "abl" / "ablation.json").read_text())
    full, ablated = (next(iter(summaries[v].values())) for v in ("full", "w/o NVP+KPO"))
    assert full["j_err_pst"] != ablated["j_err_pst"]
    assert "| LiveHPS translation |" in table
    # the model's own KPO window is the full variant: no second run, the same figures, a plot
    assert summaries["KPO window 32"] == summaries["full"] and not (tmp_path / "abl" / "kpo_window_32").exists()
    assert (tmp_path / "abl" / "window_size.png").stat().st_size > 5000
    trained = torch.load(tmp_path / "abl" / "livehps_translation" / "checkpoint.pt", weights_only=True)
    assert trained["model_config"]["translation"] == "livehps"
    torch.manual_seed(0)
    initial = build_model("livehps++", model_config("small", {"window": 16, "translation": "livehps"})).state_dict()
    head = [k for k in trained["model"] if k.startswith("translation.") and k.endswith("weight")]
    assert head and any(not torch.equal(trained["model"][k], initial[k]) for k in head)


def test_simulated_imus_follow_the_motion(body_b):
    """Noise-free readings: segment orientations are the FK global rotations; a segment moving at
    constant velocity reads zero acceleration; noisy readings stay within the noise model."""
    from livehps.data.imu import global_rotations, simulate_imus

    clip = locomotion(2, body_b, seconds=2, fps=10.0)
    with torch.no_grad():
        joints = body_b(torch.as_tensor(clip.poses, dtype=torch.float32), None,
                        torch.as_tensor(clip.trans, dtype=torch.float32)).joints.numpy()  # fmt: skip
    clean = simulate_imus(clip.poses, joints, 10.0, seed=None)
    assert clean.shape == (clip.n_frames, 4, 12)
    assert np.allclose(clean[:, 0, :9].reshape(-1, 3, 3), global_rotations(clip.poses)[:, 18], atol=1e-5)
    still = np.repeat(clip.poses[:1], 10, 0)
    moving = joints[:1] + np.arange(10)[:, None, None] * np.array([0.1, 0.0, 0.0])  # 1 m/s, no acceleration
    assert np.abs(simulate_imus(still, moving, 10.0, seed=None)[:, :, 9:]).max() < 1e-3
    noisy = simulate_imus(clip.poses, joints, 10.0, seed=3)
    assert 0.1 < np.abs(noisy[:, :, 9:] - clean[:, :, 9:]).std() < 0.6  # 0.3 m/s^2 per axis


def test_lip_trains_with_imus_and_is_refused_by_capture(tmp_path, split_path, body_b):
    from livehps.capture.io import PointSequence
    from livehps.capture.pipeline import capture_sequence

    stages = [Stage("all", 40, ["tbt", "smpl"], ["tracker", "imu", "rotation", "shape"], lr=3e-3)]
    config = TrainConfig(model="lip-small", architecture="lip", train_data=[str(split_path)],
                         model_overrides={"window": 8}, batch_size=4, stages=stages, warmup_steps=2,
                         checkpoint_every=1000, threads=1)  # fmt: skip
    torch.manual_seed(0)
    first = train(config, tmp_path / "a", body=body_b, progress=False, stop_after=1)
    last = train(config, tmp_path / "b", body=body_b, progress=False)
    assert last["smpl_joints"] < 0.5 * first["smpl_joints"], (first, last)
    model = build_model("lip", model_config("lip-small", {"window": 16}, "lip"), body=body_b).eval()
    with pytest.raises(ValueError, match="needs IMU"):
        model.infer(torch.zeros(1, 16, 256, 3), torch.zeros(1, 16, 3))
    with pytest.raises(ValueError, match="IMU readings"):
        capture_sequence(model, PointSequence([np.ones((5, 3))] * 16, np.arange(16) / 10.0, ["f"] * 16, 10.0))
    lip_path = save_model(tmp_path / "lip.pt", model, "lip", body_b)
    result = CliRunner().invoke(app, ["eval", "--checkpoint", f"LIP={lip_path}", "--data", str(split_path)])
    assert result.exit_code == 0, result.output
    assert "| LIP |" in result.output


def test_trivial_baselines_score_what_they_are(body_b, split_path):
    """Mean pose with the true root: zero pelvis error and an exact root rotation; upright: the
    head straight above the pelvis; both through the eval harness and the CLI table."""
    from livehps.body import posed
    from livehps.eval.evaluate import evaluate_detailed
    from livehps.eval.trivial import TRUE_HEADING, UPRIGHT, mean_rotations, trivial_baselines
    from livehps.synth.storage import SynthSplit

    rotations = np.array([[0.1, 0.2, 0.3], [0.12, 0.18, 0.33], [0.08, 0.22, 0.27]])[:, None].repeat(24, 1)
    assert np.allclose(mean_rotations(rotations), [0.1, 0.2, 0.3], atol=0.01)
    baselines = trivial_baselines([str(split_path)], body_b)
    split = SynthSplit(split_path)
    true_root = evaluate_detailed(baselines[TRUE_HEADING], split)
    for pred, gt in true_root.pelvis:
        assert np.abs(pred - gt).max() < 1e-4
    prediction = baselines[UPRIGHT].predict_sequence(split, 0)
    body = posed(body_b, prediction["poses"], prediction["betas"], prediction["trans"])
    up = body["joints"][:, 15] - body["joints"][:, 0]  # pelvis -> head
    assert np.all(up[:, 2] > 0.9 * np.linalg.norm(up, axis=1))
    upright = evaluate_detailed(baselines[UPRIGHT], split)
    assert true_root.summary["ang_err"] < upright.summary["ang_err"]
    assert true_root.summary["j_err_pst"] < upright.summary["j_err_pst"]
    out = CliRunner().invoke(app, ["eval", "--checkpoint", "", "--data", str(split_path), "--trivial", str(split_path)])
    assert out.exit_code == 0, out.output
    assert TRUE_HEADING in out.output and UPRIGHT in out.output
