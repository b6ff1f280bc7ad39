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
    local_pred[:, 18] = pred[:, 18]  # elbow: its children 20 and 22 inherit it; 22 is not counted
    assert angle_error_deg(pred, gt, local_pred, local_gt, paper_compatible=True) == pytest.approx(30.0 * 2 / 19)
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
    """Window stitching + GT posing + metrics: a model that returns the stored GT scores ~0."""
    import torch

    from livehps.body import BodyModel
    from livehps.config import from_dict
    from livehps.data.storage import SynthSplit, merge_split, part_path, write_part
    from livehps.eval.evaluate import evaluate_split, window_starts
    from livehps.lidar.sensor import load_sensor
    from livehps.motion.procedural import locomotion
    from livehps.scene.compose import generate_sequence
    from livehps.scene.config import SynthConfig

    assert window_starts(20, 8) == [0, 8, 12] and window_starts(16, 8) == [0, 8] and window_starts(5, 8) == []
    body = BodyModel()
    config = from_dict(SynthConfig, {"frames_per_sequence": 20, "static": {"count": [0, 0]}})
    arrays = generate_sequence(config, load_sensor("os1-128"), body, [locomotion(0, body, seconds=4)], (0, 0, 0))
    write_part(part_path(tmp_path, "test", 0), arrays)
    split = SynthSplit(merge_split(tmp_path, "test", [0]))

    class Oracle:
        config = type("Config", (), {"window": 8})()

        def __init__(self):
            self.body = body
            self.calls = []

        def infer(self, points, loc):
            start = int(np.flatnonzero(np.all(np.isclose(split.h5["loc"][:], loc[0, :1].numpy()), axis=1))[0])
            self.calls.append(start)
            window = split.window(0, start, 8, ("poses", "betas", "trans"))
            return {
                "pose_axis_angle": torch.as_tensor(window["poses"])[None],
                "betas": torch.as_tensor(window["betas"][:1]),
                "trans": torch.as_tensor(window["trans"])[None],
            }

    oracle = Oracle()
    per_sequence, summary = evaluate_split(oracle, split)
    assert oracle.calls == [0, 8, 12] and summary["frames"] == 20
    assert summary["j_err_pst"] < 1e-3 and summary["v_err_ps"] < 1e-3 and summary["ang_err"] < 0.05
    assert summary["accel_err"] < 1e-3 and summary["jitter"] > 0.0  # the GT moves: jitter needs no GT
