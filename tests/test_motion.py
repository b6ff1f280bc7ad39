from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from livehps.body import BodyModel
from livehps.motion import MotionClip, MotionFileError, load_clip, save_clip
from livehps.motion.bvh import CMU_MAPPING, import_bvh
from livehps.motion.limits import violations
from livehps.motion.ops import mirror, resample, rotate_heading, speed_warp
from livehps.motion.procedural import locomotion, random_joint_motion
from livehps.motion.quality import global_joints, jitter, measure
from livehps.motion.retarget import MAIN_CHILD, SourceMotion


@pytest.fixture(scope="module")
def body32() -> BodyModel:
    return BodyModel()


def bone_angle_error_deg(clip: MotionClip, body: BodyModel, source: SourceMotion, mapping: dict,
                         feet: bool = True) -> float:  # fmt: skip
    """Mean angle between retargeted SMPL bones and the source bones they map to (the limbs bone
    by bone, the spine from pelvis to neck: its vertebrae follow SMPL's own curvature); without
    ``feet`` the ankle -> toe bones are left out (BVH imports calibrate them: ``calibrate_feet``)."""
    joints = global_joints(clip, body)
    positions = source.positions()
    index = {n: i for i, n in enumerate(source.names)}
    errors = []
    bones = [(0, 12)] + [(j, c) for j, c in MAIN_CHILD.items() if j not in (0, 3, 6, 9)]  # the spine as one segment
    for joint, child in bones:
        if joint in mapping and child in mapping and (feet or joint not in (7, 8)):
            ours = joints[:, child] - joints[:, joint]
            theirs = positions[:, index[mapping[child]]] - positions[:, index[mapping[joint]]]
            cos = (ours * theirs).sum(-1) / np.linalg.norm(ours, axis=-1) / np.linalg.norm(theirs, axis=-1)
            errors.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return float(np.mean(errors))


def test_all_deepmimic_clips_import_with_matching_bones(body32):
    deepmimic = pytest.importorskip("livehps.motion.deepmimic")
    pytest.importorskip("pybullet_data")
    paths = deepmimic.clip_paths()
    assert len(paths) == 15
    for path in paths:
        clip = deepmimic.import_deepmimic(path, body32)
        assert clip.n_frames >= 20 and 10 <= clip.fps <= 70
        error = bone_angle_error_deg(clip, body32, deepmimic.source_motion(path), deepmimic.MAPPING)
        assert error <= 5.0, (path.name, error)
        heights = global_joints(clip, body32)[..., 2]
        assert heights.min() > -0.05  # grounded, not below the floor


def test_deepmimic_clips_are_not_moved_by_the_bvh_import_versions(body32):
    """The DeepMimic clips make every shipped split: the BVH import versions' twist resolution and
    clamping (6, 7) must not touch them. Dance a leaves the joint limits in some frames, and stays
    so; import version 7's options would have clamped it."""
    from livehps.motion import deepmimic
    from livehps.motion.retarget import IMPORT_OPTIONS, retarget

    (path,) = [p for p in deepmimic.clip_paths() if p.stem.endswith("_dance_a")]
    clip = deepmimic.import_deepmimic(path, body32)
    assert violations(clip.poses).any()
    latest = retarget(deepmimic.source_motion(path), deepmimic.MAPPING, body32, "dance_a", "DeepMimic", "",
                      options=IMPORT_OPTIONS[7])  # fmt: skip
    assert not violations(latest.poses).any() and not np.allclose(latest.poses, clip.poses)


def write_cmu_bvh(path, body: BodyModel, n_frames: int = 12, truncate: bool = False, nan_frame: int | None = None,
                  zero_offsets: tuple[int, ...] = (), frame_time: str = "0.0333333"):  # fmt: skip
    """A CMU-named BVH whose T-pose rest is our body's (cm, Y up), random ZXY Euler motion;
    ``zero_offsets``: joints placed on their parent (as CMU's LowerBack and Neck are)."""
    rest = body.J_template.double().numpy() * 100.0  # model frame is Y up already
    parents_of = {3: 0, 12: 9}
    for joint in zero_offsets:
        rest[joint] = rest[parents_of[joint]]
    names = {j: n for j, n in CMU_MAPPING.items()}
    parents = {1: 0, 2: 0, 3: 0, 4: 1, 5: 2, 6: 3, 7: 4, 8: 5, 9: 6, 10: 7, 11: 8, 12: 9, 13: 9, 14: 9, 15: 12,
               16: 13, 17: 14, 18: 16, 19: 17, 20: 18, 21: 19}  # fmt: skip
    children = {j: [c for c, p in parents.items() if p == j] for j in range(22)}
    lines, order = ["HIERARCHY"], []

    def emit(joint: int, depth: int):
        pad = "  " * depth
        offset = rest[joint] - (rest[parents[joint]] if joint in parents else 0.0)
        lines.append(f"{pad}{'ROOT' if joint == 0 else 'JOINT'} {names[joint]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset[0]:.5f} {offset[1]:.5f} {offset[2]:.5f}")
        channels = (
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            if joint == 0
            else "3 Zrotation Xrotation Yrotation"
        )
        lines.append(f"{pad}  CHANNELS {channels}")
        order.append(joint)
        for child in children[joint]:
            emit(child, depth + 1)
        if not children[joint]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 5 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(0, 0)
    rng = np.random.default_rng(0)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {frame_time}"]
    for frame in range(n_frames):
        values = [frame * 2.0, 95.0, 0.0]
        values += list(rng.normal(0, 25, 3 * len(order)))
        if frame == nan_frame:
            values[5] = float("nan")
        lines.append(" ".join(f"{v:.4f}" for v in values))
    text = "\n".join(lines)
    if truncate:
        text = text[: len(text) // 3]
    path.write_text(text)
    return path


def test_bvh_imports_with_matching_bones(tmp_path, body32):
    from livehps.motion.bvh import source_motion

    path = write_cmu_bvh(tmp_path / "walk.bvh", body32)
    clip = import_bvh(path, body32, "cmu")
    assert clip.n_frames == 12 and abs(clip.fps - 30.0) < 0.01
    source, _ = source_motion(path)
    assert bone_angle_error_deg(clip, body32, source, CMU_MAPPING) <= 5.0


def test_real_style_cmu_bvh_with_zero_length_bones_imports(tmp_path, body32):
    """CMU files put LowerBack on Hips and Neck on Spine1 (zero offsets) and run at 120 fps: the
    zero-length bones take the direction of the next real bone; every mapped bone within 5 deg
    (import version 6: twists resolved, joints where they were). This file's random rotations
    leave the limits; version 7 clamps them in, version 8 (the default) re-solves those frames inside
    them with the bones kept nearer than the clamp keeps them, and each says how many."""
    from livehps.motion.bvh import source_motion

    path = write_cmu_bvh(tmp_path / "real.bvh", body32, n_frames=24, zero_offsets=(3, 12), frame_time="0.0083333")
    clip = import_bvh(path, body32, "cmu", import_version=6)
    assert clip.n_frames == 24 and abs(clip.fps - 120.0) < 0.1 and np.isfinite(clip.poses).all()
    source, _ = source_motion(path)
    # bones that start at a zero-length joint have no direction of their own: compare the others
    mapping = {j: n for j, n in CMU_MAPPING.items() if j not in (0, 9)}
    assert bone_angle_error_deg(clip, body32, source, mapping) <= 5.0
    assert violations(clip.poses).any()
    report: dict = {}
    clamped = import_bvh(path, body32, "cmu", report=report, import_version=7)
    assert not violations(clamped.poses).any() and report["clamped"] > 0 and report["twisted"] > 0
    assert report["outside"] == 0 and report["clamped_max_deg"] >= report["clamped_median_deg"] > 0
    spread_report: dict = {}
    spread = import_bvh(path, body32, "cmu", report=spread_report)
    assert not violations(spread.poses).any() and spread_report["spread"] > 0 and spread_report["outside"] == 0
    clamp_error = bone_angle_error_deg(clamped, body32, source, mapping)
    assert bone_angle_error_deg(spread, body32, source, mapping) < clamp_error
    from typer.testing import CliRunner

    from livehps.cli import app

    said = CliRunner().invoke(app, ["motion", "import", str(path), "--out", str(tmp_path / "real.npz")]).output
    assert f"{spread_report['spread']} frames re-solved inside them" in said and "left outside" not in said
    kept = CliRunner().invoke(app, ["motion", "import", str(path), "--out", str(tmp_path / "real6.npz"),
                                    "--import-version", "6"]).output  # fmt: skip
    assert "none clamped" in kept and "left outside them" in kept


def test_bvh_mapping_from_yaml_and_unknown_mappings(tmp_path, body32):
    import yaml

    from livehps.body.skeleton import JOINT_NAMES

    table = tmp_path / "rig.yaml"
    table.write_text(yaml.safe_dump({JOINT_NAMES[j]: name for j, name in CMU_MAPPING.items()}))
    path = write_cmu_bvh(tmp_path / "walk.bvh", body32)
    assert np.allclose(import_bvh(path, body32, str(table)).poses, import_bvh(path, body32, "cmu").poses)
    with pytest.raises(MotionFileError, match="unknown mapping 'foo'"):
        import_bvh(path, body32, "foo")
    (tmp_path / "bad.yaml").write_text("elbow_of_doom: LeftArm\n")
    with pytest.raises(MotionFileError, match="bad.yaml.*not an SMPL joint"):
        import_bvh(path, body32, str(tmp_path / "bad.yaml"))


def test_bvh_bad_input_names_file_line_or_frame(tmp_path, body32):
    with pytest.raises(MotionFileError, match=r"truncated\.bvh.*(truncated|inside a joint)"):
        import_bvh(write_cmu_bvh(tmp_path / "truncated.bvh", body32, truncate=True), body32)
    with pytest.raises(MotionFileError, match=r"nan\.bvh.*frame 3"):
        import_bvh(write_cmu_bvh(tmp_path / "nan.bvh", body32, nan_frame=3), body32)
    mapping = dict(CMU_MAPPING) | {1: "LeftThigh"}
    with pytest.raises(MotionFileError, match=r"'LeftThigh'"):
        import_bvh(write_cmu_bvh(tmp_path / "named.bvh", body32), body32, mapping)


def random_clip(n_frames: int = 40, fps: float = 30.0, seed: int = 0) -> MotionClip:
    rng = np.random.default_rng(seed)
    return MotionClip(rng.normal(0, 0.3, (n_frames, 24, 3)), rng.normal(0, 1, (n_frames, 3)), fps,
                      betas=rng.normal(size=10), name="random")  # fmt: skip


def test_mirror_twice_is_identity_and_mirror_reflects_joints(body32):
    clip = random_clip()
    twice = mirror(mirror(clip, body32), body32)
    assert np.allclose(twice.poses, clip.poses) and np.allclose(twice.trans, clip.trans)
    clip.betas[:] = 0
    mirrored = mirror(clip, body32)
    joints, joints_m = global_joints(clip, body32), global_joints(mirrored, body32)
    from livehps.body.skeleton import MIRROR

    reflected = joints_m[:, list(MIRROR)] * np.array([-1.0, 1.0, 1.0])
    assert np.abs(reflected - joints).max() < 0.01  # the body model is left-right symmetric to ~mm


def test_resample_analytic_motion_is_exact():
    fps, n_frames = 30.0, 61
    t = np.arange(n_frames) / fps
    poses = np.zeros((n_frames, 24, 3))
    poses[:, 5, 2] = 0.8 * t  # constant angular velocity about z (below pi)
    trans = np.stack([1.5 * t, -0.5 * t, 0.1 + 0 * t], 1)
    out = resample(MotionClip(poses, trans, fps), 10.0)
    t10 = np.arange(out.n_frames) / 10.0
    assert out.n_frames == 21 and out.fps == 10.0
    assert np.allclose(out.poses[:, 5, 2], 0.8 * t10, atol=1e-9)
    assert np.allclose(out.trans[:, 0], 1.5 * t10, atol=1e-9)
    upsampled = resample(MotionClip(poses, trans, fps), 45.0)  # between samples: slerp is exact too
    assert np.allclose(upsampled.poses[:, 5, 2], 0.8 * np.arange(upsampled.n_frames) / 45.0, atol=1e-9)


def test_speed_warp_and_heading(body32):
    clip = random_clip(60)
    fast = speed_warp(clip, 2.0)
    assert fast.n_frames == 30 and np.allclose(fast.poses[10], clip.poses[20], atol=1e-9)
    turned = rotate_heading(clip, body32, np.pi / 2)
    a, b = global_joints(clip, body32), global_joints(turned, body32)
    assert np.allclose(Rotation.from_euler("z", np.pi / 2).apply(a.reshape(-1, 3)), b.reshape(-1, 3), atol=1e-4)


def test_clip_round_trip_and_amass_fixture(tmp_path):
    clip = random_clip()
    loaded = load_clip(save_clip(clip, tmp_path / "clip.npz"))
    assert np.array_equal(loaded.poses, clip.poses) and np.array_equal(loaded.trans, clip.trans)
    assert loaded.fps == clip.fps and np.array_equal(loaded.betas, clip.betas)
    # an AMASS SMPL-H file: 52 joints x 3, 16 betas
    rng = np.random.default_rng(1)
    smplh = rng.normal(0, 0.2, (15, 156))
    np.savez(tmp_path / "amass.npz", poses=smplh, trans=rng.normal(size=(15, 3)), betas=rng.normal(size=16),
             mocap_framerate=120.0, gender="female")  # fmt: skip
    amass = load_clip(tmp_path / "amass.npz")
    assert amass.fps == 120.0 and amass.gender == "female"
    assert np.array_equal(amass.poses[:, :22].reshape(15, -1), smplh[:, :66])
    assert not amass.poses[:, 22:].any()


def test_surreal_fixture_is_upright(tmp_path, body32):
    from scipy.io import savemat

    from livehps.motion.amass import import_surreal

    n_frames = 6
    savemat(tmp_path / "run0_c0001_info.mat", {"pose": np.zeros((72, n_frames)), "shape": np.zeros((10, n_frames)),
            "trans": np.zeros((3, n_frames)), "zrot": np.array([[0.3]])})  # fmt: skip
    clip = import_surreal(tmp_path / "run0_c0001_info.mat")
    joints = global_joints(clip, body32)
    assert clip.fps == 30.0
    assert joints[0, 15, 2] - joints[0, 7, 2] > 1.0  # head well above the ankle: standing along +Z


def test_bad_clip_values_name_the_frame(tmp_path):
    clip = random_clip()
    clip.trans[7, 1] = np.inf
    with pytest.raises(MotionFileError, match="trans is non-finite at frame 7"):
        clip.validate()
    np.savez(tmp_path / "broken.npz", poses=np.zeros((5, 72)), mocap_framerate=10.0)
    with pytest.raises(MotionFileError, match=r"broken\.npz: missing key 'trans'"):
        load_clip(tmp_path / "broken.npz")


def test_procedural_motion_within_limits_with_realistic_jitter(body32):
    generated = [random_joint_motion(3, body32, seconds=6), locomotion(4, body32, seconds=6),
                 locomotion(5, body32, seconds=6, gait="run")]  # fmt: skip
    assert random_joint_motion(3, body32, seconds=6).poses.tobytes() == generated[0].poses.tobytes()  # seeded
    for clip in generated:
        assert violations(clip.poses, margin_deg=0.5).mean() == 0.0, clip.name
        assert measure(clip, body32).penetration_max < 1e-6
    real = []
    deepmimic = pytest.importorskip("livehps.motion.deepmimic")
    if not deepmimic.pybullet_available():
        pytest.skip("pybullet not installed")
    for path in deepmimic.clip_paths():
        clip = resample(deepmimic.import_deepmimic(path, body32), 10.0)
        real.append(jitter(global_joints(clip, body32), 10.0))
    for clip in generated:
        value = jitter(global_joints(resample(clip, 10.0), body32), 10.0)
        assert 0.25 * min(real) <= value <= max(real), (clip.name, value, min(real), max(real))


def test_body_model_float64_used_for_quality_is_consistent(body):
    clip = random_clip(10)
    a = global_joints(clip, body)
    b = global_joints(clip, BodyModel())
    assert np.abs(a - b).max() < 1e-4


def test_blend_continues_the_first_clip_and_shape_regrounds(body32):
    from livehps.motion.ops import blend, with_shape

    walk, run = locomotion(7, body32, seconds=3), locomotion(8, body32, seconds=3, gait="run")
    joined = blend(walk, run, body32, frames=10)
    assert joined.n_frames == walk.n_frames + run.n_frames - 10
    pelvis = global_joints(joined, body32)[:, 0]
    step = np.linalg.norm(np.diff(pelvis[:, :2], axis=0), axis=1) * joined.fps
    assert step.max() < 5.0  # no jump at the seam (runs are ~3 m/s)
    tall = with_shape(walk, body32, np.array([2.5]))
    lowest = measure(tall, body32)
    assert lowest.penetration_max < 1e-6 and tall.betas[0] == 2.5


def test_render_clip_writes_an_animated_gif(tmp_path, body32):
    from PIL import Image

    from livehps.viz.motion import render_clip

    clip = locomotion(9, body32, seconds=1)
    for mode in ("skeleton", "mesh"):
        path = render_clip(clip, body32, tmp_path / f"{mode}.gif", mode=mode, fps=10.0, max_frames=4)
        with Image.open(path) as image:
            assert image.n_frames == 4
            image.seek(2)
            pixels = np.asarray(image.convert("L"))
            assert pixels.min() < 200  # something was drawn on the white page
    import imageio_ffmpeg

    video = render_clip(clip, body32, tmp_path / "clip.mp4", mode="skeleton", fps=10.0, max_frames=5)
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert frames == 5
    with pytest.raises(ValueError, match=r"\.avi"):
        render_clip(clip, body32, tmp_path / "x.avi")


def write_one_axis_bvh(path, body: BodyModel, clip: MotionClip) -> None:
    """``clip`` as a game-studio BVH: every OFFSET along +Y (the all-zero pose points every limb
    up), each joint's axes turned from SMPL's by its own rest correction ``C_j`` (the minimal
    rotation from +Y to its rest bone after a twist about +Y), so the file's local rotations are
    ``C_p^T L_j C_j``."""
    from livehps.body.skeleton import JOINT_NAMES, PARENTS
    from livehps.motion.retarget import Y_UP_TO_Z_UP, _minimal_rotation

    rest = body.J_template.double().numpy()  # Y up, metres: the file's units
    main = {j: c for j, c in MAIN_CHILD.items() if c < 22}
    twists = np.random.default_rng(0).uniform(60, 150, 22)  # the rig's own axes, turned about each bone
    correction = {j: (_minimal_rotation(np.array([0.0, 1.0, 0.0]), rest[main[j]] - rest[j]) if j in main else np.eye(3))
                  @ Rotation.from_euler("y", twists[j], degrees=True).as_matrix() for j in range(22)}  # fmt: skip
    local = Rotation.from_rotvec(clip.poses[:, :22].reshape(-1, 3)).as_matrix().reshape(clip.n_frames, 22, 3, 3)
    lines, order = ["HIERARCHY"], []
    children = {j: [c for c in range(22) if PARENTS[c] == j] for j in range(22)}

    def emit(joint: int, depth: int) -> None:
        pad = "  " * depth
        parent = PARENTS[joint]
        offset = np.zeros(3) if parent < 0 else correction[parent].T @ (rest[joint] - rest[parent])
        channels = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if parent < 0 else \
            "3 Zrotation Xrotation Yrotation"  # fmt: skip
        lines.extend([f"{pad}{'ROOT' if parent < 0 else 'JOINT'} {JOINT_NAMES[joint]}", f"{pad}{{"])
        lines.extend([f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}", f"{pad}  CHANNELS {channels}"])
        order.append(joint)
        for child in children[joint]:
            emit(child, depth + 1)
        if not children[joint]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 0.05 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {clip.n_frames}", f"Frame Time: {1 / clip.fps:.7f}"]
    to_y_up = Y_UP_TO_Z_UP.T
    for t in range(clip.n_frames):
        values = list(to_y_up @ (clip.trans[t] + rest[0] @ Y_UP_TO_Z_UP.T))
        for joint in order:
            parent = PARENTS[joint]
            if parent < 0:
                rotation = to_y_up @ local[t, 0] @ correction[0]
            else:
                rotation = correction[parent].T @ local[t, joint] @ correction[joint]
            values += list(Rotation.from_matrix(rotation).as_euler("ZXY", degrees=True))
        lines.append(" ".join(f"{v:.6f}" for v in values))
    path.write_text("\n".join(lines) + "\n")


def test_bvh_with_every_limb_along_one_axis_imports_without_twist(tmp_path, body32):
    """A rest pose with all limbs along +Y: the bone directions alone leave every twist open. The
    position solver (the default) puts the walk back within the joint limits with matching bones;
    composing the file's rotations (``method='rotations'``) gives the candy-wrapper knees, which
    import version 6's twist resolution mends with every joint where it was."""
    from livehps.motion.bvh import SMPL_MAPPING, source_motion

    walk = locomotion(1, body32, seconds=2.0, fps=30.0)
    walk.poses[:, 22:] = 0.0
    path = tmp_path / "one_axis.bvh"
    write_one_axis_bvh(path, body32, walk)
    source, _ = source_motion(path)
    mapping = {j: n for j, n in SMPL_MAPPING.items() if j < 22}
    solved = import_bvh(path, body32, "smpl")
    composed = import_bvh(path, body32, "smpl", method="rotations", import_version=5)
    assert violations(walk.poses).mean() < 0.01  # the source walk is within the limits
    assert violations(solved.poses).mean() < 0.03, violations(solved.poses).mean()
    knees = violations(composed.poses)[:, [4, 5]].mean()
    assert knees > 0.5, knees  # twisted
    mended = import_bvh(path, body32, "smpl", method="rotations", import_version=6)
    assert violations(mended.poses)[:, [4, 5]].mean() == 0.0
    mended_joints, composed_joints = global_joints(mended, body32), global_joints(composed, body32)
    offset = mended_joints[:, 0] - composed_joints[:, 0]  # the turned feet ground the clip a few mm apart
    assert np.ptp(offset, axis=0).max() < 1e-5 and np.abs(offset[:, :2]).max() < 1e-5
    assert np.abs(mended_joints - offset[:, None] - composed_joints).max() < 1e-5
    assert bone_angle_error_deg(solved, body32, source, mapping) <= 5.0
    knee_twist = np.degrees(np.abs(Rotation.from_rotvec(solved.poses[:, 4]).as_euler("XYZ")[:, 1:])).max()
    assert knee_twist < 25.0, knee_twist  # a hinge: bend about x, no twist about the shin


def test_slightly_hyperextended_elbows_import_as_such_not_as_half_turn_twists(tmp_path, body32):
    """An arm 8 degrees past straight: its elbow points forward, the opposite of a bent arm's. The
    importer reads it as a hyperextension (as CMU's near-straight arms are), not as the shoulder
    twisted half a turn with the elbow bent forwards (05_11's arms before import version 4)."""
    walk = locomotion(1, body32, seconds=1.0, fps=30.0)
    walk.poses[:, 22:] = 0.0
    walk.poses[:, 18] = [0.0, np.radians(8.0), 0.0]  # the left elbow bends with negative y
    walk.poses[:, 19] = [0.0, -np.radians(8.0), 0.0]
    path = tmp_path / "straight_arms.bvh"
    write_one_axis_bvh(path, body32, walk)
    solved = import_bvh(path, body32, "smpl")
    for shoulder, elbow, sign in ((16, 18, 1.0), (17, 19, -1.0)):
        relative = Rotation.from_rotvec(walk.poses[:, shoulder]).inv() * Rotation.from_rotvec(solved.poses[:, shoulder])
        assert np.degrees(relative.magnitude()).max() < 20.0  # a straight arm's twist is a guess; not half a turn
        bend = sign * np.degrees(Rotation.from_rotvec(solved.poses[:, elbow]).as_euler("XYZ")[:, 1])
        assert np.all(np.abs(bend - 8.0) < 2.0), bend  # hyperextended by 8 degrees
    assert violations(solved.poses)[:, [18, 19]].mean() == 0.0  # the limits allow 10 degrees


def test_an_elbow_folded_shut_behind_the_head_imports_bent_forwards(tmp_path, body32):
    """The arm overhead, its elbow pointing forward and folded 165 degrees (the hand behind the
    head): a limb folded nearly shut lies as close to its line as a straight one. Import version 5
    bends it as captured; version 4 read it as hyperextended and bent it ~165 degrees backwards."""
    walk = locomotion(1, body32, seconds=1.0, fps=30.0)
    walk.poses[:, 1:] = 0.0
    # the left arm up (T-pose x -> y) with its elbow pointing forward (the T-pose's back, -z, -> +z)
    overhead = Rotation.from_matrix(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))
    walk.poses[:, 16] = overhead.as_rotvec()
    walk.poses[:, 18] = [0.0, -np.radians(165.0), 0.0]  # the left elbow bends with negative y
    path = tmp_path / "folded.bvh"
    write_one_axis_bvh(path, body32, walk)
    errors = {}  # (shoulder, elbow) rotation errors, degrees
    for version in (4, 5):
        clip = import_bvh(path, body32, "smpl", import_version=version)
        truth, solved = Rotation.from_rotvec(walk.poses[:, [16, 18]]), Rotation.from_rotvec(clip.poses[:, [16, 18]])
        errors[version] = np.degrees((truth.inv() * solved).magnitude()).T  # (2 joints, T)
    assert errors[5][0].max() < 10.0 and errors[5][1].max() < 10.0, errors[5]
    # bent backwards by as much, the upper arm turned half a turn (the forearm lands where it was)
    assert errors[4][0].min() > 150.0 and errors[4][1].min() > 25.0, errors[4]
    with pytest.raises(MotionFileError, match="unknown import version 3"):
        import_bvh(path, body32, "smpl", import_version=3)


def test_feet_calibrate_flat_on_the_floor_whatever_the_shin_does(body32):
    """A rig whose toe joint sits level with the ankle, standing in a plie (shins leaning 25
    degrees forward) throughout: ``floor`` turns the flat foot to SMPL's rest pitch, as it would an
    upright stance; ``shin`` matches the shin-foot angle instead, so the lean points the toes down."""
    from livehps.motion.retarget import Y_UP_TO_Z_UP, calibrate_feet

    smpl_rest = body32.J_template.double().numpy()
    rest_foot = smpl_rest[10] - smpl_rest[7]
    rest_pitch = np.degrees(np.arcsin(-rest_foot[1] / np.linalg.norm(rest_foot)))
    rest = smpl_rest @ Y_UP_TO_Z_UP.T  # Z up, facing -y
    n_frames = 30

    def pitch(points: dict, toe: int, ankle: int) -> float:
        foot = points[toe][0] - points[ankle][0]
        return float(np.degrees(np.arcsin(-foot[2] / np.linalg.norm(foot))))

    shin_pitches = []
    for lean in (0.0, 25.0):
        points = {j: np.repeat(rest[j][None], n_frames, 0) for j in range(24)}
        for knee, ankle, toe in ((4, 7, 10), (5, 8, 11)):
            shin = np.linalg.norm(rest[knee] - rest[ankle])
            points[knee] = points[ankle] + shin * np.array([0.0, -np.sin(np.radians(lean)), np.cos(np.radians(lean))])
            points[toe] = points[ankle] + np.array([0.0, -0.12, 0.0])  # level with the ankle
        floor, _ = calibrate_feet(points, smpl_rest, fps=10.0, reference="floor")
        shin_matched, _ = calibrate_feet(points, smpl_rest, fps=10.0, reference="shin")
        assert pitch(floor, 10, 7) == pytest.approx(rest_pitch, abs=0.5)
        shin_pitches.append(pitch(shin_matched, 10, 7))
    assert shin_pitches[1] - shin_pitches[0] == pytest.approx(25.0, abs=1.0)  # the lean points the toes down
    assert rest_pitch > 15.0  # SMPL's toes sit below its ankle
    with pytest.raises(ValueError, match="unknown foot reference"):
        calibrate_feet(points, smpl_rest, fps=10.0, reference="heel")


def test_excess_over_the_limits_is_measured_in_degrees():
    """``excess_deg``: 0 inside the table (an elbow bent 120 degrees: only its second Euler solution
    is inside), the distance past it outside (the left elbow bent 170 against 155; a knee
    hyperextended 25 against 10), a shoulder inside its swing-twist cone counts as inside, and
    ``violations`` is the excess over the margin."""
    from livehps.motion.limits import excess_deg

    poses = np.zeros((4, 24, 3))
    poses[0, 18] = [0.0, -np.radians(120.0), 0.0]
    poses[1, 18] = [0.0, -np.radians(170.0), 0.0]
    poses[2, 4] = [-np.radians(25.0), 0.0, 0.0]
    # an arm swung back: y 100 is past the Euler box (65), and so is the other solution (x 180 past 100)
    poses[3, 16] = Rotation.from_euler("XYZ", [0.0, 100.0, -60.0], degrees=True).as_rotvec()
    excess = excess_deg(poses)
    assert excess[0].max() == pytest.approx(0.0, abs=1e-6)
    assert excess[1, 18] == pytest.approx(15.0, abs=1e-6) and excess[2, 4] == pytest.approx(15.0, abs=1e-6)
    assert excess[3, 16] == 0.0 and excess[:, 0].max() == 0.0
    assert np.array_equal(violations(poses, 14.0), excess > 14.0) and violations(poses, 14.0)[[1, 2], [18, 4]].all()


def test_clamping_keeps_elbows_bent_past_a_right_angle():
    """An elbow bent 120 degrees has only the second XYZ Euler solution inside the table: the clamp
    keeps it as it is (it was clipped to a different rotation in scipy's solution); a knee bent
    170 degrees clamps to the table's 155."""
    from livehps.motion.limits import clamp_to_limits

    poses = np.zeros((2, 24, 3))
    poses[0, 18] = [0.0, -np.radians(120.0), 0.0]
    poses[1, 4] = [np.radians(170.0), 0.0, 0.0]
    clamped = clamp_to_limits(poses)
    assert np.allclose(clamped[0], poses[0], atol=1e-9)
    assert np.isclose(np.degrees(np.linalg.norm(clamped[1, 4])), 155.0) and not violations(clamped).any()


def test_twists_resolved_by_the_limits_keep_every_joint_where_it_was(body):
    """``twist_into_limits``: an ankle turned a half turn about its foot bone (the foot joint turned
    back, so nothing moves) and a knee twisted 60 degrees about the shin (the ankle turned back) are
    brought inside the table with every joint position unchanged (1e-6 m); a pose inside it is left
    as it is; an elbow bent 170 degrees, which no twist mends, is left for ``project_into_limits``,
    which clips it to the table's 155 and reports the 15 degrees it took; import version 7 does both."""
    from livehps.body import posed
    from livehps.motion.limits import excess_deg, project_into_limits
    from livehps.motion.retarget import IMPORT_OPTIONS, into_limits, twist_into_limits

    rest = body.J_template.double().numpy()
    rng = np.random.default_rng(3)
    poses = np.zeros((4, 24, 3))
    poses[:, 0] = Rotation.from_euler("x", 90, degrees=True).as_rotvec()
    poses[:, [1, 2, 16, 17]] = rng.uniform(-0.2, 0.2, (4, 4, 3))
    poses[:, [4, 5]] = [0.5, 0.0, 0.0]  # knees bent ~29 degrees

    def twist_pair(frame: int, joint: int, child: int, degrees: float) -> None:
        axis = rest[{7: 10, 4: 7}[joint]] - rest[joint]
        twist = Rotation.from_rotvec(np.radians(degrees) * axis / np.linalg.norm(axis))
        poses[frame, joint] = (Rotation.from_rotvec(poses[frame, joint]) * twist).as_rotvec()
        poses[frame, child] = (twist.inv() * Rotation.from_rotvec(poses[frame, child])).as_rotvec()

    twist_pair(1, 7, 10, 180.0)
    twist_pair(2, 4, 7, 60.0)
    poses[3, 18] = [0.0, -np.radians(170.0), 0.0]
    before = excess_deg(poses)
    assert before[0].max() == 0.0 and before[1, [7, 10]].max() > 90 and before[2, [4, 7]].max() > 20
    resolved, changed = twist_into_limits(poses, rest)
    after = excess_deg(resolved)
    assert after[:3].max() == pytest.approx(0.0, abs=1e-6) and changed >= 2
    assert np.array_equal(resolved[0], poses[0])
    assert np.array_equal(resolved[3], poses[3])  # no twist mends a bend

    def joints(p: np.ndarray) -> np.ndarray:
        return posed(body, p, np.zeros((len(p), 10)), np.zeros((len(p), 3)))["joints"]

    assert np.abs(joints(resolved) - joints(poses)).max() < 1e-6  # a micrometre: float32 posing
    clamped, clipped = project_into_limits(resolved)
    assert excess_deg(clamped).max() == 0.0 and clipped[3, 18] == pytest.approx(15.0, abs=1e-3)
    assert np.array_equal(clamped[:3], resolved[:3])
    assert np.degrees(np.linalg.norm(clamped[3, 18])) == pytest.approx(155.0, abs=1e-6)
    report: dict = {}
    final = into_limits(poses, rest, IMPORT_OPTIONS[7], report)
    assert np.allclose(final, clamped) and report["clamped"] == 1
    assert report["clamped_max_deg"] == pytest.approx(15.0, abs=1e-3)
    assert np.array_equal(into_limits(poses, rest, IMPORT_OPTIONS[5]), poses)


def test_spreading_into_the_limits_keeps_the_bones_the_clamp_moves(body):
    """``spread_into_limits`` (import version 8): a deep bend with both hips flexed 150 degrees
    (the table's 130; the spine straight) is re-solved inside the table with every kept bone
    within 5 degrees of where it was (the pelvis tips forward), where the clamp moves each thigh
    20 degrees; an elbow bent 175 degrees opens by moving both arm bones about half the 20
    degrees of excess; an upper arm twisted 10 degrees past its swing-twist cone and far outside
    the Euler box comes back inside the cone by its twist alone (no bone moves; the clamp into the
    box moves them); a pose inside the table is left exactly as it was."""
    import torch

    from livehps.motion.limits import (
        LIMITS_DEG,
        SHOULDER_AXES,
        euler_xyz,
        excess_deg,
        other_solution,
        project_into_limits,
    )
    from livehps.motion.retarget import FOOT_BONES, KEPT_BONES, _bone_directions, spread_into_limits

    rest = body.J_template.double().numpy()
    poses = np.zeros((4, 24, 3))
    poses[:, 0] = Rotation.from_euler("x", 90, degrees=True).as_rotvec()
    poses[1, [1, 2]] = Rotation.from_euler("x", -150, degrees=True).as_rotvec()  # both thighs up and forward
    poses[2, 18] = [0.0, -np.radians(175.0), 0.0]
    axis = SHOULDER_AXES[16]  # the left upper arm's rest direction
    across = np.cross(axis, np.cross([0.0, 0.0, 1.0], axis))
    swing = Rotation.from_rotvec(np.radians(100.0) * across / np.linalg.norm(across))
    poses[3, 16] = (swing * Rotation.from_rotvec(np.radians(110.0) * axis)).as_rotvec()  # twisted 10 past the cone
    before = excess_deg(poses)
    assert before[0].max() == 0.0 and before[1, [1, 2]].min() > 19 and before[2, 18] > 19 and before[3, 16] > 0

    def bone_change_deg(moved: np.ndarray) -> np.ndarray:
        def directions(p: np.ndarray) -> np.ndarray:
            local = [torch.as_tensor(Rotation.from_rotvec(p[:, j]).as_matrix()) for j in range(24)]
            return _bone_directions(local, torch.as_tensor(rest), KEPT_BONES + FOOT_BONES)[0].numpy()

        cos = (directions(moved) * directions(poses)).sum(-1)[:, : len(KEPT_BONES)]
        return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))

    spread, count = spread_into_limits(poses, rest)
    clamped, _ = project_into_limits(poses)
    assert count == 3 and np.array_equal(spread[0], poses[0])
    assert excess_deg(spread).max() == 0.0
    change, clamp_change = bone_change_deg(spread), bone_change_deg(clamped)
    assert clamp_change[1].max() > 19 and change[1].max() < 5.0  # the deep bend
    tipped = (Rotation.from_rotvec(spread[1, 0]).inv() * Rotation.from_rotvec(poses[1, 0])).magnitude()
    assert np.degrees(tipped) > 10  # the pelvis tipped forward
    assert clamp_change[2].max() > 19 and 9.0 < change[2].max() < 11.0  # the elbow: half the excess each
    assert change[3].max() < 1.0 < clamp_change[3].max()  # the twist about the arm moves no bone
    low, high = LIMITS_DEG[16, :, 0], LIMITS_DEG[16, :, 1]
    angles = euler_xyz(spread[3:4])[0, 16]
    in_box = [bool(np.all((low <= a) & (a <= high))) for a in (angles, other_solution(angles))]
    assert excess_deg(spread[3:4])[0, 16] == 0.0 and not any(in_box)  # inside by the cone, not the box


def test_runs_fly_walks_go_backwards_and_side_steps_travel_sideways(body32):
    """Generated locomotion styles: a run with stance_share < 0.5 leaves the floor with both feet
    (the pelvis on a ballistic arc) while the library's walk never does; a reversed walk travels
    backwards; a side-step script travels to the side it steps to."""
    from livehps.motion.everyday import action_segment, backward

    def feet_off(clip: MotionClip) -> np.ndarray:
        ankles = global_joints(clip, body32)[:, [7, 8], 2]  # a planted foot's ankle sits at its lowest
        return (ankles > np.percentile(ankles, 10, axis=0) + 0.03).all(1)

    flying = locomotion(2, body32, seconds=3.0, fps=60.0, gait="run", stance_share=0.3)
    run = locomotion(2, body32, seconds=3.0, fps=60.0, gait="run")
    walk = locomotion(2, body32, seconds=3.0, fps=60.0, gait="walk")
    assert 0.1 < feet_off(flying).mean() < 0.4 and feet_off(run).mean() == 0.0 and feet_off(walk).mean() == 0.0
    assert not violations(flying.poses, margin_deg=0.01).any()  # ankles clamped onto the limit, to rounding

    def along_facing(clip: MotionClip) -> np.ndarray:
        facing = Rotation.from_rotvec(clip.poses[:, 0]).apply([0.0, 0.0, 1.0])[:, :2]
        left = Rotation.from_rotvec(clip.poses[:, 0]).apply([1.0, 0.0, 0.0])[:, :2]
        step = np.diff(global_joints(clip, body32)[:, 0, :2], axis=0)
        return np.array([(step * facing[1:]).sum(), (step * left[1:]).sum()])  # metres forward, to the left

    forward, _ = along_facing(walk)
    backwards, _ = along_facing(backward(walk))
    assert forward > 2.0 and backwards < -2.0
    for seed in range(3):  # side steps alone: the body travels sideways, hardly forwards or backwards
        steps = action_segment(np.random.default_rng(seed), body32, 4.0, actions={"side_steps": 1.0})
        forward, left = along_facing(steps)
        assert abs(left) > 0.25 and abs(forward) < 0.5 * abs(left), (forward, left)
        assert violations(steps.poses).mean() < 0.01


CMU = __import__("pathlib").Path(__file__).resolve().parents[2] / "shared" / "mocap" / "cmu"


@pytest.mark.skipif(not CMU.is_dir(), reason="the CMU mocap folder (../shared/mocap/cmu) is not on this machine")
@pytest.mark.parametrize("clip_name, rig", [("02/02_01.bvh", "iclone"), ("131/131_03.bvh", "cmu-3dsmax"),
                                            ("60/60_10.bvh", "cmu-daz")])  # fmt: skip
def test_real_cmu_clips_of_every_rig_import(body32, clip_name, rig):
    """One real file of each rig: the name table is found by itself, every bone (the spine as
    one segment) within 5 degrees, the joint limits kept on (almost) every frame, and where the rig
    has toes the feet stand flat (heel and toes within 8 mm of each other's height at contact; the
    shin-matched calibration of import version 4 left the heels 12-17 mm up on these two)."""
    from livehps.motion.bvh import detect_mapping, load_mapping, parse_bvh, source_motion
    from livehps.motion.retarget import driven_joints

    path = CMU / clip_name
    names = [joint.name for joint in parse_bvh(path)[0]]
    assert detect_mapping(names) == rig
    clip = import_bvh(path, body32, fps=10.0)
    assert 9.5 <= clip.fps <= 10.5 and np.isfinite(clip.poses).all()
    source, _ = source_motion(path)
    step = round(source.fps / clip.fps)
    source.rotations, source.root_positions = source.rotations[::step], source.root_positions[::step]
    mapping = {j: n for j, n in load_mapping(rig).items() if n in names}
    mapping = {j: n for j, n in mapping.items() if j in driven_joints(source, mapping)}
    assert bone_angle_error_deg(clip, body32, source, mapping, feet=False) <= 5.0
    assert violations(clip.poses).mean() < 0.05
    if {10, 11} <= set(mapping):  # the feet calibrated flat on the floor: heel and toes down together at contact
        from livehps.motion.retarget import foot_contacts, heel_above_toes, posed_heights, sole_heights

        posed = posed_heights(clip, body32)
        contact = foot_contacts(*sole_heights(clip, body32, posed=posed)[:2])
        heels = heel_above_toes(posed[0], body32)
        for side in range(2):
            heel = np.median(heels[contact[:, side], side])
            assert abs(heel) < 0.008, heel
    assert not (CMU / "01").exists()  # subject 01 is reserved for evaluation


def test_pose_coverage_ignores_place_and_heading_and_matches_brute_force(body32):
    """``motion/coverage``: a clip turned and moved is covered exactly by the original; other
    distances equal the brute-force mean per-joint distance; leave-one-out skips the clip's group."""
    from livehps.motion import coverage
    from livehps.motion.ops import offset_path

    walk = locomotion(0, body32, seconds=3, fps=10.0)
    moved = offset_path(rotate_heading(walk, body32, 2.1), np.array([4.0, -3.0, 0.0]))
    moved.name = "moved"
    assert coverage.coverage([walk], [moved], body32)[0].distances_mm.max() < 1e-3
    other = random_clip(30, fps=10.0, seed=3)
    (result,) = coverage.coverage([walk], [other], body32)
    library = coverage.pose_features(walk, body32)
    query = coverage.pose_features(other, body32)
    brute = 1000 * np.linalg.norm(query[:, None] - library[None], axis=-1).mean(-1).min(1)
    assert np.allclose(result.distances_mm, brute, atol=1e-6) and result.median_mm > 50
    assert result.share_over_100mm == pytest.approx((brute > 100).mean())
    mirrored = mirror(walk, body32)
    results = coverage.leave_one_out([walk, mirrored, other], [walk.name, other.name], body32,
                                     lambda name: name.replace("_mirror", ""))  # fmt: skip
    assert [r.name for r in results] == [walk.name, other.name]
    alone = coverage.coverage([other], [walk], body32)[0]  # the walk's own mirror was left out
    assert np.allclose(results[0].distances_mm, alone.distances_mm)


def test_coverage_by_body_half_finds_each_half_in_its_own_clip(body32):
    """``part="lower"`` / ``"upper"`` compare only that half's joints: a walk whose legs live in one
    library clip and whose arms and spine live in another is covered exactly half by half (so
    ``"halves"`` is 0) but not as a whole."""
    import dataclasses

    from livehps.motion import coverage

    walk = locomotion(0, body32, seconds=3, fps=10.0)
    other = random_clip(walk.n_frames, fps=10.0, seed=4)
    legs = [j for j in coverage.LOWER_BODY if j]  # the root (0) stays the walk's in both library clips
    arms = [j for j in range(1, 24) if j not in legs]
    walk_legs = walk.poses.copy()
    walk_legs[:, arms] = other.poses[:, arms]
    walk_arms = walk.poses.copy()
    walk_arms[:, legs] = other.poses[:, legs]
    library = [dataclasses.replace(walk, poses=walk_legs, name="legs"),
               dataclasses.replace(walk, poses=walk_arms, name="arms")]  # fmt: skip
    (lower,) = coverage.coverage(library, [walk], body32, part="lower")
    (upper,) = coverage.coverage(library, [walk], body32, part="upper")
    (whole,) = coverage.coverage(library, [walk], body32)
    assert lower.distances_mm.max() < 1e-3 and upper.distances_mm.max() < 1e-3
    (halves,) = coverage.coverage(library, [walk], body32, part="halves")
    assert halves.distances_mm.max() < 1e-3
    assert whole.median_mm > 30.0
    with pytest.raises(ValueError, match="unknown body part"):
        coverage.coverage(library, [walk], body32, part="arms")


def test_contact_grounding_keeps_the_feet_on_the_floor_despite_a_low_frame(body32):
    """One crouch or capture glitch below the feet (3 frames dropped by 16 cm, as the boxing clip
    the issue found): grounding on the lowest vertex floats every other frame by 16 cm; grounding
    on the feet's contacts keeps them within 3 cm of the floor where they stand."""
    import dataclasses

    from livehps.motion.retarget import foot_contacts, ground, sole_heights

    walk = locomotion(0, body32, seconds=4, fps=30.0)
    trans = walk.trans.copy()
    trans[50:53, 2] -= 0.16
    glitch = dataclasses.replace(walk, trans=trans)
    for method, floats in (("lowest", True), ("contacts", False)):
        grounded = ground(dataclasses.replace(glitch, trans=glitch.trans.copy()), body32, method)
        soles, speed, _ = sole_heights(grounded, body32)
        contact = foot_contacts(soles, speed)
        contact[50:53] = False
        assert contact.mean() > 0.3  # a walk stands on one foot or two most of the time
        heights = soles[contact]
        if floats:
            assert np.median(heights) > 0.12
        else:
            assert np.percentile(np.abs(heights), 95) < 0.03, np.percentile(np.abs(heights), 95)


def test_foot_calibration_turns_a_rigs_foot_to_smpls_neutral_angle(body32):
    """A rig whose toe joint sits level with the ankle (as the iClone and 3dsMax CMU rigs): the
    standing foot's angle to the shin becomes SMPL's rest angle (import version 4's ``shin``
    reference); a foot built at SMPL's own angle is left as it is."""
    from livehps.motion.retarget import _angle_deg, calibrate_feet

    rest = body32.J_template.double().numpy() @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]).T  # Y up -> Z up
    smpl_angle = _angle_deg(rest[4] - rest[7], rest[10] - rest[7])
    n_frames = 40
    points = {j: np.repeat(rest[j][None], n_frames, 0) for j in range(24)}
    level = points[7] + np.array([0.0, -0.12, 0.0])  # the toe straight ahead of the ankle, at its height
    points_level = points | {10: level, 11: points[8] + np.array([0.0, -0.12, 0.0])}
    calibrated, corrections = calibrate_feet(points_level, body32.J_template.double().numpy(), 10.0, reference="shin")
    level_angle = _angle_deg(points_level[4] - points_level[7], level - points_level[7])[0]
    assert 85.0 < level_angle < 100.0 < smpl_angle - 10.0
    assert _angle_deg(calibrated[4] - calibrated[7], calibrated[10] - calibrated[7]) == pytest.approx(
        smpl_angle, abs=0.1
    )
    assert corrections[7] == pytest.approx(smpl_angle - level_angle, abs=0.01)
    unchanged, corrections = calibrate_feet(points, body32.J_template.double().numpy(), 10.0, reference="shin")
    assert np.allclose(unchanged[10], points[10], atol=1e-6) and abs(corrections[7]) < 0.01


def test_everyday_motion_is_varied_balanced_and_within_limits(body32):
    """Generated everyday clips: deterministic from the seed, ~30 s at 10 Hz, within the joint
    limits, on the floor (a cross-fade dips under 3 cm at most; the body within 5 cm of it but for jumps),
    feet skating no more than the DeepMimic clips do, and the activities there: low (crouch,
    squat, kneel, sit), hands above the head, travelling and standing still."""
    from livehps.motion import deepmimic
    from livehps.motion.everyday import everyday_clip
    from livehps.motion.retarget import lowest_vertex_height

    clips = [everyday_clip(seed, body32) for seed in range(3)]
    again = everyday_clip(1, body32)
    assert np.array_equal(again.poses, clips[1].poses) and np.array_equal(again.trans, clips[1].trans)
    assert not np.allclose(clips[0].poses[:50], clips[1].poses[:50])
    pelvis, hands_over_head, speeds, skating = [], [], [], []
    for clip in clips:
        assert clip.fps == 10.0 and 30.0 <= clip.duration <= 45.0 and clip.name.startswith("everyday_")
        assert violations(clip.poses).mean() < 0.01
        lowest = lowest_vertex_height(clip, body32)
        assert lowest.min() > -0.03 and np.mean(lowest < 0.05) > 0.97  # blends are lifted onto it; jumps leave it
        joints = global_joints(clip, body32)
        pelvis.append(joints[:, 0, 2].min())
        hands_over_head.append(np.mean(joints[:, [20, 21], 2].max(1) > joints[:, 15, 2]))
        speeds.append(np.linalg.norm(np.diff(joints[:, 0, :2], axis=0), axis=1) * clip.fps)
        skating.append(measure(clip, body32).foot_skating)
    assert min(pelvis) < 0.65  # someone crouched, knelt or sat (standing pelvis ~0.9 m)
    assert max(hands_over_head) > 0.01
    speeds = np.concatenate(speeds)
    assert np.mean(speeds < 0.2) > 0.2 and np.mean(speeds > 1.0) > 0.2  # standing and walking both
    reference = [measure(deepmimic.import_deepmimic(p, body32), body32).foot_skating for p in deepmimic.clip_paths()]
    assert np.mean(skating) <= np.median(reference)


def test_generator_version_5_tilts_the_pelvis_and_version_4_is_kept(body32):
    """Version 5's action keys tilt the pelvis (``vary_key``; version 4's stays upright to rounding)
    within 45 degrees of upright, and turn the hips out; version 4 stays what it was (another
    stream of numbers: the same seed gives different clips); the versions are checked;
    ``_turned`` keeps a child's world rotation while its parent tilts."""
    from livehps.motion.everyday import _turned, action_segment, everyday_clip, key_pose, vary_key

    def tilt_deg(poses: np.ndarray) -> np.ndarray:
        up = Rotation.from_rotvec(poses[:, 0]).apply([0.0, 1.0, 0.0])  # the body's canonical up, in the world
        return np.degrees(np.arccos(np.clip(up[:, 2], -1, 1)))

    old = action_segment(np.random.default_rng(4), body32, 8.0, version=4)
    new = action_segment(np.random.default_rng(4), body32, 8.0, version=5)
    assert tilt_deg(old.poses).max() < 1e-6
    assert np.median(tilt_deg(new.poses)) > 2.0 and tilt_deg(new.poses).max() < 45.0
    assert violations(new.poses).mean() < 0.01
    kick = vary_key(np.random.default_rng(0), key_pose(np.random.default_rng(1), "front_kick", "left"), "kick")
    assert kick["pelvis"][2] >= 0.0  # the free (left) leg's side raised
    tilt = Rotation.from_euler("XYZ", (12.0, 0.0, -7.0), degrees=True)
    child = (20.0, -5.0, 10.0)
    assert np.allclose((tilt * Rotation.from_euler("XYZ", _turned(child, tilt), degrees=True)).as_matrix(),
                       Rotation.from_euler("XYZ", child, degrees=True).as_matrix())  # fmt: skip
    four, five = everyday_clip(2, body32, version=4), everyday_clip(2, body32, version=5)
    assert not np.allclose(four.poses[:40], five.poses[:40])
    with pytest.raises(ValueError, match="unknown everyday generator version 3"):
        everyday_clip(0, body32, version=3)


def test_layered_clips_take_the_legs_of_one_clip_and_the_arms_of_another(body32):
    """``ops.layer``: the lower clip's pelvis, legs and path, the upper clip's spine and arms (at
    speed 1 from its start: frame for frame), never below the floor, named ``lower+upper``;
    ``layered_clips`` pairs clips of different groups only; ``leave_one_out`` keeps a layered clip
    away from both its parents: a clip layered over itself would cover it exactly."""
    from livehps.motion import coverage
    from livehps.motion.catalogue import layered_clips, real_clips
    from livehps.motion.ops import UPPER_BODY, layer, mirror
    from livehps.motion.retarget import lowest_vertex_height
    from livehps.synth.run import clip_group

    walk = locomotion(0, body32, seconds=3, fps=10.0, gait="walk")
    arms = replace(random_joint_motion(1, body32, seconds=2, fps=10.0), source="BVH (arms.bvh)", name="arms")
    walk = replace(walk, source="BVH (walk.bvh)", name="walk")
    layered = layer(walk, arms, body32)
    lower = [j for j in range(24) if j not in UPPER_BODY]
    assert layered.name == "walk+arms" and layered.n_frames == walk.n_frames
    assert np.array_equal(layered.poses[:, lower], walk.poses[:, lower])
    assert np.allclose(layered.poses[: arms.n_frames, UPPER_BODY], arms.poses[:, UPPER_BODY], atol=1e-9)
    assert np.allclose(layered.poses[arms.n_frames :, UPPER_BODY], arms.poses[: walk.n_frames - arms.n_frames,
                       UPPER_BODY], atol=1e-9)  # looped  # fmt: skip
    assert lowest_vertex_height(layered, body32).min() > -1e-6
    assert np.allclose(layered.trans[:, :2], walk.trans[:, :2])
    parents = real_clips([walk, mirror(walk, body32), arms, replace(walk, name="everyday_0", source="procedural")])
    assert [c.name for c in parents] == ["walk", "walk_mirror", "arms"]
    from livehps.synth.run import layering_parents

    crawl = replace(walk, name="deepmimic_crawl_mirror")  # an ood group of the synthesis configs
    assert [c.name for c in layering_parents([*parents, crawl])] == ["walk", "walk_mirror", "arms"]
    made = layered_clips(parents, 6, body32, clip_group, seed=2)
    assert len(made) == 6 and all(len({clip_group(p) for p in c.name.split("+")}) == 2 for c in made)
    with pytest.raises(ValueError, match="two groups"):
        layered_clips(parents[:2], 1, body32, clip_group)
    itself = layer(walk, walk, body32)
    assert coverage.coverage([itself], [walk], body32)[0].distances_mm.max() < 1e-6
    (alone,) = coverage.leave_one_out([walk, arms, itself], ["walk"], body32, clip_group)
    (others,) = coverage.coverage([arms], [walk], body32)
    assert np.allclose(alone.distances_mm, others.distances_mm) and alone.median_mm > 10.0


def test_arm_variants_turn_the_arms_only_within_the_limits_and_stay_out_of_their_parents_group(body32):
    """``ops.vary_arms``: the collars, shoulders and elbows take smooth seeded offsets inside the
    generation limits, every other joint and the horizontal path are unchanged, no vertex goes
    below the floor; the variant belongs to its parent's group, so the leave-one-out never sees it
    (an unturned variant would cover its parent exactly)."""
    from livehps.motion import coverage
    from livehps.motion.catalogue import arm_variants, real_clips
    from livehps.motion.limits import GENERATION_LIMITS_DEG, clamp_to_limits
    from livehps.motion.ops import ARM_SPREAD_RAD, mirror, vary_arms
    from livehps.motion.retarget import lowest_vertex_height
    from livehps.synth.run import clip_group

    walk = replace(locomotion(0, body32, seconds=4, fps=10.0, gait="walk"), name="walk", source="BVH (walk.bvh)")
    varied = vary_arms(walk, body32, seed=3)
    arms = list(ARM_SPREAD_RAD)
    others = [j for j in range(24) if j not in arms]
    assert varied.name == "walk~arms3" and varied.source == "arms" and clip_group("walk_mirror~arms3") == "walk"
    assert np.array_equal(varied.poses[:, others], walk.poses[:, others])
    assert np.allclose(varied.trans[:, :2], walk.trans[:, :2]) and lowest_vertex_height(varied, body32).min() > -1e-6
    turned = np.linalg.norm(varied.poses[:, arms] - walk.poses[:, arms], axis=-1)
    change = varied.poses[:, arms] - walk.poses[:, arms]
    assert turned.mean() > 0.1  # the arms moved, smoothly: from frame to frame by a fraction of that
    assert np.linalg.norm(np.diff(change, axis=0), axis=-1).max() < 0.5 * turned.max()
    assert np.allclose(clamp_to_limits(varied.poses, GENERATION_LIMITS_DEG)[:, arms], varied.poses[:, arms], atol=1e-9)
    assert np.array_equal(vary_arms(walk, body32, seed=3).poses, varied.poses)
    assert not np.allclose(vary_arms(walk, body32, seed=4).poses, varied.poses)
    made = arm_variants([walk, mirror(walk, body32)], 5, body32, seed=1)
    assert len(made) == 5 and len({c.name for c in made}) == 5 and {clip_group(c.name) for c in made} == {"walk"}
    assert real_clips([walk, *made]) == [walk]  # variants are not captured clips: never layering parents
    unturned = vary_arms(walk, body32, seed=5, scale=0.0)
    assert coverage.coverage([unturned], [walk], body32)[0].distances_mm.max() < 1e-6
    jog = replace(locomotion(1, body32, seconds=3, fps=10.0, gait="run"), name="jog")
    (alone,) = coverage.leave_one_out([walk, jog, unturned], ["walk"], body32, clip_group)
    assert np.allclose(alone.distances_mm, coverage.coverage([jog], [walk], body32)[0].distances_mm)


def test_everyday_clips_train_only_and_leave_the_library_split(body32, tmp_path, monkeypatch):
    """Generated clips are cached, always train, and adding them changes no library clip's split."""
    from livehps.motion.catalogue import everyday_clips
    from livehps.scene.config import SynthConfig
    from livehps.synth.run import assign_splits

    monkeypatch.setenv("LIVEHPS_CACHE", str(tmp_path))
    generated = everyday_clips(3, body32)
    assert len(list((tmp_path / "clips" / "everyday").glob("*.npz"))) == 3
    assert np.array_equal(everyday_clips(3, body32)[2].poses, generated[2].poses)
    library = [locomotion(seed, body32, seconds=2) for seed in range(12)]
    for clip, seed in zip(library, range(12), strict=True):
        clip.name = f"procedural_walk_{seed}"
    config = SynthConfig()
    before = assign_splits(library, config.split_ratio, 0, config=config)
    after = assign_splits(library + generated, config.split_ratio, 0, config=config)
    assert {c.name for c in after["train"]} == {c.name for c in before["train"]} | {c.name for c in generated}
    for split in ("val", "test"):
        assert [c.name for c in after[split]] == [c.name for c in before[split]]
