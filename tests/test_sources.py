"""Real-dataset loaders on fixtures written in their documented formats (REFERENCE section 4)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
import yaml
from scipy.io import savemat
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from livehps.body import BodyModel
from livehps.cli import app
from livehps.data.sources import DatasetFormatError, load_source, resolve_data
from livehps.motion.procedural import locomotion
from livehps.synth.storage import SynthSplit


@pytest.fixture(scope="module")
def body_s() -> BodyModel:
    return BodyModel()


@pytest.fixture(scope="module")
def walk(body_s):
    """16 frames of a walk: poses, SMPL trans, betas, joints and a vertex subset as 'scan points'."""
    clip = locomotion(5, body_s, seconds=2, fps=10.0)
    clip.betas = np.linspace(-1, 1, 10)
    with torch.no_grad():
        out = body_s(torch.as_tensor(clip.poses, dtype=torch.float32),
                     torch.as_tensor(clip.betas, dtype=torch.float32)[None].expand(clip.n_frames, -1),
                     torch.as_tensor(clip.trans, dtype=torch.float32))  # fmt: skip
    points = out.vertices.numpy()[:, ::23].astype(np.float64)  # ~300 surface points per frame
    return {"poses": clip.poses[:16], "trans": clip.trans[:16], "betas": clip.betas, "joints": out.joints.numpy()[:16],
            "points": points[:16]}  # fmt: skip


def freemotion_fixture(path, walk, motion_ids=("m0",)) -> None:
    """The FreeMotion test pickle: per-frame dicts, three views, views 2/3 rotated by rot1/rot2."""
    rot = [np.eye(3), Rotation.from_euler("z", 90, degrees=True).as_matrix(),
           Rotation.from_euler("z", -120, degrees=True).as_matrix()]  # fmt: skip
    frames = []
    for motion in motion_ids:
        for t in range(16):
            frame = {"motion_id": motion, "gt": walk["poses"][t].reshape(72), "shape": walk["betas"],
                     "rot1": rot[1], "rot2": rot[2], "pc": walk["points"][t]}  # fmt: skip
            for view in (1, 2, 3):
                frame[f"pc_{view}"] = walk["points"][t] @ rot[view - 1].T
                frame[f"T_{view}"] = rot[view - 1] @ walk["joints"][t, 0]
            frames.append(frame)
    path.write_bytes(pickle.dumps(frames))


def test_freemotion_views_apply_their_rotations(tmp_path, walk, body_s):
    freemotion_fixture(tmp_path / "test.pkl", walk)
    records = load_source(f"freemotion:{tmp_path / 'test.pkl'}", body_s)
    assert len(records) == 3 and all(float(r["fps"]) == 10.0 for r in records)
    rot2 = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    assert np.abs(records[0]["joints"] - walk["joints"]).max() < 1e-3  # view 1: the GT as it is
    assert np.abs(records[1]["joints"] - walk["joints"] @ rot2.T).max() < 1e-3  # view 2: rotated by rot1
    assert np.abs(records[1]["loc"] - (walk["points"] @ rot2.T).mean(1)).max() < 0.1
    assert np.allclose(records[0]["betas"][0], walk["betas"], atol=1e-6)


def test_freemotion_obj_selects_listed_motions(tmp_path, walk, body_s):
    freemotion_fixture(tmp_path / "test.pkl", walk, ("m0", "m1"))
    (tmp_path / "obj.txt").write_text("m1\n")
    records = load_source(f"freemotion-obj:{tmp_path / 'test.pkl'}?select={tmp_path / 'obj.txt'}", body_s)
    assert [str(r["clip"]) for r in records] == ["m1/view1", "m1/view2", "m1/view3"]
    with pytest.raises(DatasetFormatError, match="needs \\?select"):
        load_source(f"freemotion-obj:{tmp_path / 'test.pkl'}", body_s)


def sloper4d_fixture(path, walk, noise: bool = False) -> None:
    clouds = [walk["points"][t] for t in range(16)]
    if noise:  # a small far cluster the toolkit's largest-cluster rule drops
        clouds = [np.concatenate([c, c[:20] + [3.0, 0, 0]]) for c in clouds]
    labels = {"framerate": 20, "first_person": {"lidar_traj": np.zeros((16, 9))},
              "second_person": {"opt_pose": walk["poses"].reshape(16, 72), "opt_trans": walk["trans"],
                                "beta": walk["betas"], "gender": "neutral", "point_clouds": clouds,
                                "point_frame": np.arange(16)}}  # fmt: skip
    path.write_bytes(pickle.dumps(labels))


def test_sloper4d_labels_and_crop_rule(tmp_path, walk, body_s):
    sloper4d_fixture(tmp_path / "seq001_labels.pkl", walk, noise=True)
    (record,) = load_source(f"sloper4d:{tmp_path / 'seq001_labels.pkl'}", body_s)
    assert float(record["fps"]) == 20.0 and np.abs(record["joints"] - walk["joints"]).max() < 1e-3
    assert record["n_points"][0] == len(walk["points"][0]) + 20
    (cropped,) = load_source(f"sloper4d:{tmp_path / 'seq001_labels.pkl'}?crop=1", body_s)
    first = cropped["raw_points"][: cropped["raw_offsets"][1]]
    # the far cluster is gone; the 0.05 m ground band takes the soles
    assert 0.8 * len(walk["points"][0]) < len(first) <= len(walk["points"][0])
    assert first[:, 0].max() < walk["points"][0][:, 0].max() + 1e-4


def test_noisemotion_groups_surreal_frames(tmp_path, walk, body_s):
    surreal = tmp_path / "surreal"
    surreal.mkdir()
    n_surreal = 3 * 16 + 2
    pose = np.zeros((72, n_surreal))
    pose[50, :] = np.linspace(0, 1, n_surreal)  # left elbow bends over the clip
    arrays = {"pose": pose, "shape": np.zeros((10, n_surreal)), "trans": np.zeros((3, n_surreal)), "zrot": [[0.3]]}
    savemat(surreal / "clip01.mat", arrays)
    record = {"points": [walk["points"][t] for t in range(16)], "trans": walk["trans"], "target_name": "clip01"}
    np.save(tmp_path / "view0.npy", np.array(record, dtype=object), allow_pickle=True)
    (loaded,) = load_source(f"noisemotion:{tmp_path}", body_s)
    assert np.allclose(loaded["poses"][:, 16, 2], pose[50, 3 * np.arange(16) + 1], atol=1e-6)  # frames 3i+1
    assert float(loaded["fps"]) == 10.0


def test_malformed_and_hostile_files_are_refused(tmp_path, walk, body_s):
    freemotion_fixture(tmp_path / "ok.pkl", walk)
    frames = pickle.loads((tmp_path / "ok.pkl").read_bytes())
    del frames[3]["gt"]
    (tmp_path / "bad.pkl").write_bytes(pickle.dumps(frames))
    with pytest.raises(DatasetFormatError, match=r"bad\.pkl\[3\].*missing key 'gt'"):
        load_source(f"freemotion:{tmp_path / 'bad.pkl'}", body_s)

    class Hostile:
        def __reduce__(self):
            return (print, ("pwned",))

    (tmp_path / "evil_labels.pkl").write_bytes(pickle.dumps({"framerate": 20, "x": Hostile()}))
    with pytest.raises(DatasetFormatError, match="refusing to unpickle builtins.print"):
        load_source(f"sloper4d:{tmp_path / 'evil_labels.pkl'}", body_s)
    sloper4d_fixture(tmp_path / "short_labels.pkl", walk)
    labels = pickle.loads((tmp_path / "short_labels.pkl").read_bytes())
    labels["second_person"]["point_clouds"] = labels["second_person"]["point_clouds"][:10]
    (tmp_path / "short_labels.pkl").write_bytes(pickle.dumps(labels))
    result = CliRunner().invoke(app, ["data", "check", f"sloper4d:{tmp_path / 'short_labels.pkl'}"])
    assert result.exit_code == 2 and "'point_clouds' has 10 frames, opt_pose 16" in result.output


def test_data_check_and_mixed_source_training(tmp_path, walk, body_s):
    freemotion_fixture(tmp_path / "fm.pkl", walk)
    sloper4d_fixture(tmp_path / "s4d_labels.pkl", walk)
    result = CliRunner().invoke(app, ["data", "check", f"freemotion:{tmp_path / 'fm.pkl'}"])
    assert result.exit_code == 0 and "3 sequences, 48 frames at [10.0] Hz" in result.output
    paths = resolve_data([f"freemotion:{tmp_path / 'fm.pkl'}", f"sloper4d:{tmp_path / 's4d_labels.pkl'}"],
                         tmp_path / "cache", body_s)  # fmt: skip
    assert [SynthSplit(p).n_sequences for p in paths] == [3, 1]
    config = {
        "model": "small",
        "batch_size": 2,
        "warmup_steps": 1,
        "checkpoint_every": 100,
        "validate_every": 1000,
        "threads": 1,
        "model_overrides": {"window": 8},
        "stages": [{"name": "all", "steps": 3, "losses": ["tbt", "smpl"], "train": ["tracker", "rotation"]}],
    }
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(config))
    data = f"freemotion:{tmp_path / 'fm.pkl'},sloper4d:{tmp_path / 's4d_labels.pkl'}"
    result = CliRunner().invoke(app, ["train", "--out", str(tmp_path / "run"), "--config", str(tmp_path / "tiny.yaml"),
                                      "--data", data])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (tmp_path / "run" / "checkpoint.pt").exists() and "smpl_joints=" in result.output
