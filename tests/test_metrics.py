import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from livehps.eval.metrics import (
    accel_error,
    angle_error_deg,
    jitter,
    mean_error_mm,
    pck,
    procrustes_aligned,
    pst_error_mm,
    sequence_metrics,
    summarise,
)

RNG = np.random.default_rng(0)


def skeleton(frames: int = 10) -> np.ndarray:
    """(T, 24, 3) joints, pelvis (joint 0) at the origin."""
    joints = RNG.normal(0, 0.3, (1, 24, 3)).repeat(frames, 0)
    joints[:, 0] = 0.0
    return joints


def identity_rotations(frames: int = 10) -> np.ndarray:
    return np.tile(np.eye(3), (frames, 24, 1, 1))


def test_pure_translation_offset():
    gt = skeleton() + np.array([5.0, 2.0, 0.0])
    offset = np.array([0.03, -0.04, 0.0])  # 50 mm
    pred = gt + offset
    assert mean_error_mm(pred - pred[:, :1], gt - gt[:, :1]) == pytest.approx(0.0, abs=1e-9)  # PS
    for compatible in (False, True):
        assert pst_error_mm(pred, gt, pred[:, 0], gt[:, 0], compatible) == pytest.approx(50.0)


def test_pst_sign_difference_of_the_paper_code():
    gt = skeleton()
    pred = gt.copy()
    pred[:, 5] += [0.1, 0.0, 0.0]  # one joint 100 mm off (local error)
    pred += [0.1, 0.0, 0.0]  # and the whole body 100 mm off (translation error), same direction
    true_global = pst_error_mm(pred, gt, pred[:, 0], gt[:, 0])
    compatible = pst_error_mm(pred, gt, pred[:, 0], gt[:, 0], paper_compatible=True)
    # global: joint 5 is 200 mm off, the others 100 mm; paper code: joint 5 at 0, the others 100 mm
    assert true_global == pytest.approx((200 + 23 * 100) / 24)
    assert compatible == pytest.approx((0 + 23 * 100) / 24)


def test_rotation_of_one_joint():
    gt = identity_rotations()
    pred = gt.copy()
    pred[:, 18] = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    assert angle_error_deg(pred, gt) == pytest.approx(30.0 / 24)
    local_gt, local_pred = identity_rotations(), identity_rotations()
    # elbow (18): the LiveHPS chains run leaf -> root, so the product reaches 18 and its *ancestors*
    # 16 and 13 on the left-arm chain; 9, 6, 3 and 0 are overwritten by later chains (identity)
    local_pred[:, 18] = pred[:, 18]
    assert angle_error_deg(pred, gt, local_pred, local_gt, paper_compatible=True) == pytest.approx(30.0 * 3 / 19)
    with pytest.raises(ValueError, match="local rotations"):
        angle_error_deg(pred, gt, paper_compatible=True)


def test_constant_velocity_has_zero_jitter_and_a_known_jerk():
    fps = 10.0
    t = np.arange(20) / fps
    moving = skeleton(20) + (np.array([1.5, 0.0, 0.0]) * t[:, None])[:, None]  # 1.5 m/s, no jerk
    assert jitter(moving, fps) == pytest.approx(0.0, abs=1e-9)
    assert accel_error(moving, skeleton(20), fps) == pytest.approx(0.0, abs=1e-9)
    cubic = skeleton(20) + (np.array([0.0, 0.0, 2.0]) * t[:, None] ** 3)[:, None]  # x = 2 t^3 -> jerk 12 m/s^3
    assert jitter(cubic, fps) == pytest.approx(12.0 / 100)
    quadratic = skeleton(20) + (np.array([0.0, 3.0, 0.0]) * t[:, None] ** 2)[:, None]  # a = 6 m/s^2
    assert accel_error(quadratic, skeleton(20), fps) == pytest.approx(6.0)
    assert jitter(moving[:3], fps) == 0.0 and accel_error(moving[:2], moving[:2], fps) == 0.0


def test_procrustes_and_pck():
    gt = skeleton(3)
    rotation = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    pred = 1.2 * gt @ rotation.T + 0.5
    assert mean_error_mm(procrustes_aligned(pred, gt), gt) == pytest.approx(0.0, abs=1e-6)
    near = gt + np.array([0.1, 0.0, 0.0])  # 0.1 m < 0.3 x 0.5127
    assert pck(near, gt, 0.3) == 1.0 and pck(gt + 0.2, gt, 0.3) == 0.0


def test_sequence_metrics_and_frame_weighted_summary():
    def sample(frames, shift):
        joints = skeleton(frames)
        vertices = RNG.normal(0, 0.3, (frames, 50, 3))
        gt = {"joints": joints, "vertices": vertices, "rotations": identity_rotations(frames),
              "local_rotations": identity_rotations(frames)}  # fmt: skip
        pred = {key: value.copy() for key, value in gt.items()}
        pred["joints"] = pred["joints"] + shift
        pred["vertices"] = pred["vertices"] + shift
        return pred, gt

    first = sequence_metrics(*sample(10, np.array([0.01, 0, 0])), fps=10.0)
    second = sequence_metrics(*sample(30, np.array([0.05, 0, 0])), fps=10.0)
    assert first.j_err_pst == pytest.approx(10.0) and first.j_err_ps == pytest.approx(0.0, abs=1e-9)
    assert first.trans_err == pytest.approx(10.0) and first.ang_err == pytest.approx(0.0, abs=1e-6)
    summary = summarise([first, second])
    assert summary["j_err_pst"] == pytest.approx((10 * 10 + 30 * 50) / 40) and summary["frames"] == 40


def test_evaluation_harness_on_a_perfect_predictor(tmp_path):
    """Windowing (capture's: overlapping, Hann-blended) + GT posing + metrics: a model that returns
    the stored GT scores ~0, and it is asked for the windows capture would run."""
    import torch

    from livehps.body import BodyModel
    from livehps.config import from_dict
    from livehps.eval.evaluate import evaluate_split
    from livehps.lidar.sensor import load_sensor
    from livehps.models.windowing import window_starts
    from livehps.motion.procedural import locomotion
    from livehps.rotations import axis_angle_to_matrix
    from livehps.scene.config import SynthConfig
    from livehps.synth.compose import generate_sequence
    from livehps.synth.storage import SynthSplit, merge_split, part_path, write_part

    assert window_starts(20, 8, 4) == [0, 4, 8, 12] and window_starts(16, 8, 8) == [0, 8]
    assert window_starts(20, 8, 8) == [0, 8, 12]
    body = BodyModel()
    config = from_dict(SynthConfig, {"frames_per_sequence": 20, "static": {"count": [0, 0]}})
    arrays = generate_sequence(config, load_sensor("os1-128"), body, [locomotion(0, body, seconds=4)], (0, 0, 0))
    write_part(part_path(tmp_path, "test", 0), arrays)
    split = SynthSplit(merge_split(tmp_path, "test", [0]))
    stored_loc = split.h5["loc"][:]

    class Oracle:  # the model contract: a window length, no extra inputs, no segmenter, infer()
        config = type("Config", (), {"window": 8})()
        uses_imu = False
        segmenter = None

        def __init__(self):
            self.body = body
            self.calls = []

        def infer(self, points, loc, vertex_ids=None):
            rotmat, pelvis, betas = [], [], []
            for window_loc in loc:
                start = int(np.flatnonzero(np.all(np.isclose(stored_loc, window_loc[:1].numpy()), axis=1))[0])
                self.calls.append(start)
                window = split.window(0, start, 8, ("poses", "betas", "joints"))
                rotmat.append(axis_angle_to_matrix(torch.as_tensor(window["poses"], dtype=torch.float32)))
                pelvis.append(torch.as_tensor(window["joints"][:, 0]))
                betas.append(torch.as_tensor(window["betas"][0]))
            return {"rotmat": torch.stack(rotmat), "translation": torch.stack(pelvis), "betas": torch.stack(betas)}

    oracle = Oracle()
    per_sequence, summary = evaluate_split(oracle, split)
    assert oracle.calls == [0, 4, 8, 12] and summary["frames"] + summary["unseen_frames"] == 20
    assert summary["j_err_pst"] < 1e-3 and summary["v_err_ps"] < 1e-3 and summary["ang_err"] < 0.05
    assert summary["accel_err"] < 1e-3 and summary["jitter"] > 0.0  # the GT moves: jitter needs no GT
    assert summary["gt_jitter"] == pytest.approx(summary["jitter"], rel=1e-3)  # the prediction is the GT here


def test_paper_angle_follows_the_livehps_chains_by_hand():
    """Spine3 (9) turned 40 degrees: every chain through 9 stores 40 degrees at 9, 6, 3 and 0, the
    joints before 9 on the arm chains (13-20) stay at the identity, and the last chain (the root
    alone) overwrites joint 0 with its own local rotation (identity): 3 of 19 joints at 40 degrees.
    The standard (geodesic, global) error differs: every descendant of 9 is turned."""
    from livehps.eval.metrics import chain_accumulated

    local_gt, local_pred = identity_rotations(), identity_rotations()
    local_pred[:, 9] = Rotation.from_euler("x", 40, degrees=True).as_matrix()
    stored = chain_accumulated(local_pred)
    turned = {j for j in range(24) if not np.allclose(stored[0, j], np.eye(3))}
    assert turned == {9, 6, 3}
    compatible = angle_error_deg(local_pred, local_gt, local_pred, local_gt, paper_compatible=True)
    assert compatible == pytest.approx(40.0 * 3 / 19)
    global_pred = identity_rotations()
    descendants = {9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23}
    for joint in descendants:
        global_pred[:, joint] = local_pred[:, 9]
    assert angle_error_deg(global_pred, identity_rotations()) == pytest.approx(40.0 * len(descendants) / 24)


def test_frames_without_a_human_point_are_scored_apart():
    """A person hidden in frames 4-6 (the prediction there 17 m off): the scored figures are those
    of the seen frames, Jitter and Accel Err skip the stencils that touch a hidden frame, and the
    hidden frames' error is reported alone."""
    from livehps.eval.metrics import sequence_metrics, summarise

    rng = np.random.default_rng(0)
    frames = 12
    gt_joints = rng.normal(size=(1, 24, 3)) + 0.05 * np.arange(frames)[:, None, None]  # steady motion
    pred_joints = gt_joints + 0.01
    pred_joints[4:7] += 17.0
    rotations = identity_rotations(frames)

    def body(joints):
        return {"joints": joints, "vertices": joints.copy(), "rotations": rotations, "local_rotations": rotations}

    seen = np.ones(frames, dtype=bool)
    seen[4:7] = False
    scored = sequence_metrics(body(pred_joints), body(gt_joints), 10.0, seen=seen)
    assert scored.frames == 9 and scored.unseen_frames == 3
    assert scored.j_err_pst == pytest.approx(10 * np.sqrt(3))  # 0.01 m on each axis
    assert scored.j_err_pst_unseen == pytest.approx(1000 * np.linalg.norm([17.01] * 3), rel=1e-6)
    assert scored.jitter == pytest.approx(0.0, abs=1e-9) and scored.accel_err == pytest.approx(0.0, abs=1e-9)
    everything = sequence_metrics(body(pred_joints), body(gt_joints), 10.0)
    assert everything.j_err_pst > 100 * scored.j_err_pst and everything.jitter > 1.0
    summary = summarise([scored, everything])
    assert summary["frames"] == 21 and summary["unseen_share"] == pytest.approx(3 / 24)


def test_saved_predictions_recompute_and_equal_capture(tmp_path):
    """``livehps eval --save-predictions``: every metric recomputed from the saved arrays by an
    independent implementation (scipy rotations, explicit loops) agrees to 0.01 with the report;
    capturing the same sequence's raw frames with ``capture`` gives the same joints and numbers."""
    import json

    import torch
    from typer.testing import CliRunner

    from livehps.body import BodyModel
    from livehps.body.skeleton import PARENTS
    from livehps.capture.io import PointSequence
    from livehps.capture.pipeline import capture_sequence
    from livehps.cli import app
    from livehps.config import from_dict
    from livehps.lidar.sensor import load_sensor
    from livehps.models import build_model
    from livehps.models.segmenter import SEGMENT_BY_DEFAULT, load_segmenter
    from livehps.models.windowing import MIRROR_BY_DEFAULT
    from livehps.motion.procedural import locomotion
    from livehps.scene.config import SynthConfig
    from livehps.synth.compose import generate_sequence
    from livehps.synth.storage import SynthSplit, merge_split, part_path, write_part
    from livehps.train.loop import model_config, save_model

    body = BodyModel()
    config = from_dict(SynthConfig, {"frames_per_sequence": 44, "static": {"count": [1, 1]}})
    arrays = generate_sequence(config, load_sensor("os1-128"), body, [locomotion(2, body, seconds=6)], (0, 0, 0))
    write_part(part_path(tmp_path / "d", "test", 0), arrays)
    split_path = merge_split(tmp_path / "d", "test", [0])
    torch.manual_seed(0)
    model = build_model("livehps++", model_config("small", {}), body=body).eval()
    checkpoint = save_model(tmp_path / "model.pt", model, "livehps++", body)
    options = ["--out", str(tmp_path / "out"), "--save-predictions", str(tmp_path / "pred")]
    result = CliRunner().invoke(app, ["eval", "--checkpoint", f"M={checkpoint}", "--data", str(split_path), *options])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "out" / "results.json").read_text())["M"]["d/test"]["summary"]
    saved = np.load(tmp_path / "pred" / "M" / "d" / "test" / "sequence_000.npz")
    assert "pred_poses" in (tmp_path / "pred" / "README.md").read_text()

    # independent recomputation on the frames with a human point
    seen, fps = saved["seen"], float(saved["fps"])
    pj, gj = saved["pred_joints"], saved["gt_joints"]

    def global_rotations(poses: np.ndarray) -> list[list[Rotation]]:
        out = []
        for frame in poses:
            chain: list[Rotation] = []
            for joint, parent in enumerate(PARENTS):
                local = Rotation.from_rotvec(frame[joint])
                chain.append(local if parent < 0 else chain[parent] * local)
            out.append(chain)
        return out

    pred_rot, gt_rot = global_rotations(saved["pred_poses"]), global_rotations(saved["gt_poses"])
    frames = np.flatnonzero(seen)
    ps = np.mean([np.linalg.norm((pj[t] - pj[t, 0]) - (gj[t] - gj[t, 0]), axis=1).mean() for t in frames]) * 1000
    pst = np.mean([np.linalg.norm(pj[t] - gj[t], axis=1).mean() for t in frames]) * 1000
    angle = np.mean([np.degrees((pred_rot[t][j].inv() * gt_rot[t][j]).magnitude()) for t in frames for j in range(24)])
    accel = [np.linalg.norm((pj[t - 1] - 2 * pj[t] + pj[t + 1]) - (gj[t - 1] - 2 * gj[t] + gj[t + 1]), axis=1).mean()
             for t in range(1, len(pj) - 1) if seen[t - 1 : t + 2].all()]  # fmt: skip
    jerk = [np.linalg.norm(pj[t + 2] - 3 * pj[t + 1] + 3 * pj[t] - pj[t - 1], axis=1).mean()
            for t in range(1, len(pj) - 2) if seen[t - 1 : t + 3].all()]  # fmt: skip
    mine = {"j_err_ps": ps, "j_err_pst": pst, "ang_err": angle, "accel_err": np.mean(accel) * fps**2,
            "jitter": np.mean(jerk) * fps**3 / 100}  # fmt: skip
    for key, value in mine.items():
        assert abs(summary[key] - value) < 0.01, (key, summary[key], value)
    assert summary["frames"] == seen.sum() and summary["j_err_pst"] > 10  # an untrained model: errors are large

    # the product: capture of the same raw frames gives the same joints (same windows, same blend)
    split = SynthSplit(split_path)
    n_frames = split.sequence_length(0)
    raw = [split.raw_frame(0, k)[0].astype(np.float64) for k in range(n_frames)]
    sequence = PointSequence(raw, np.arange(n_frames) / fps, [f"frame {k}" for k in range(n_frames)], fps)
    model.use_segmenter(load_segmenter() if SEGMENT_BY_DEFAULT else None)  # as eval ran it
    model.mirror = MIRROR_BY_DEFAULT
    captured = capture_sequence(model, sequence).joints
    np.testing.assert_allclose(captured, pj, atol=1e-4)
    captured_pst = np.mean([np.linalg.norm(captured[t] - gj[t], axis=1).mean() for t in frames]) * 1000
    assert abs(captured_pst - summary["j_err_pst"]) < 0.01
