"""The capture product: readers, windowed blending, exports that read back, bad input, --crop."""

from __future__ import annotations

import hashlib
import struct

import numpy as np
import pytest
import torch
from scenes import two_people_scans
from typer.testing import CliRunner

from livehps.body import BodyModel
from livehps.body.skeleton import JOINT_NAMES
from livehps.capture import capture, load_model
from livehps.capture.crop import track_people
from livehps.capture.io import CaptureInputError, PointSequence, read_frame, read_input
from livehps.capture.pipeline import FLAG_MISSING, capture_sequence
from livehps.cli import app
from livehps.config import from_dict
from livehps.lidar.sensor import load_sensor
from livehps.models import build_model
from livehps.motion.bvh import source_motion
from livehps.motion.procedural import locomotion
from livehps.motion.retarget import Y_UP_TO_Z_UP
from livehps.scene.config import SynthConfig
from livehps.synth.compose import generate_sequence
from livehps.train.loop import model_config, save_model


@pytest.fixture(scope="module")
def body_cap() -> BodyModel:
    return BodyModel()


@pytest.fixture(scope="module")
def model(body_cap):
    torch.manual_seed(0)
    return build_model("livehps++", model_config("small", {}), body=body_cap).eval()


@pytest.fixture(scope="module")
def checkpoint(model, body_cap, tmp_path_factory):
    return save_model(tmp_path_factory.mktemp("ckpt") / "model.pt", model, "livehps++", body_cap)


@pytest.fixture(scope="module")
def frames(body_cap) -> list[np.ndarray]:
    """48 frames of a synthesised, cropped walker among objects (the synthesis pipeline's output)."""
    config = from_dict(SynthConfig, {"frames_per_sequence": 48, "distance_m": [7.0, 9.0],
                                     "static": {"count": [1, 1]}, "dynamic": {"count": [0, 0]}})  # fmt: skip
    record = generate_sequence(config, load_sensor("os1-128"), body_cap, [locomotion(3, body_cap, seconds=6)],
                               (0, 0, 0))  # fmt: skip
    offsets = record["raw_offsets"]
    return [record["raw_points"][offsets[k] : offsets[k + 1]].astype(np.float64) for k in range(len(offsets) - 1)]


def write_pcd(path, points: np.ndarray, binary: bool) -> None:
    header = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
              f"WIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\n"
              f"DATA {'binary' if binary else 'ascii'}\n")  # fmt: skip
    table = np.concatenate([points, np.ones((len(points), 1))], 1).astype("<f4")
    body = table.tobytes() if binary else "".join(" ".join(f"{v:.6f}" for v in row) + "\n" for row in table).encode()
    path.write_bytes(header.encode() + body)


def write_frames(folder, frames: list[np.ndarray], fmt: str) -> None:
    import laspy
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    for k, points in enumerate(frames):
        path = folder / f"{k:06d}.{fmt}"
        if fmt == "ply":
            trimesh.PointCloud(points).export(path)
        elif fmt == "pcd":
            write_pcd(path, points, binary=k % 2 == 0)  # both encodings in one folder
        elif fmt in ("las", "laz"):
            las = laspy.create(point_format=0, file_version="1.2")
            las.header.scales = [0.0001] * 3
            las.header.offsets = points.min(0) if len(points) else [0, 0, 0]
            las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
            las.write(path)
        elif fmt == "bin":
            np.concatenate([points, np.zeros((len(points), 1))], 1).astype("<f4").tofile(path)
        elif fmt == "npy":
            np.save(path, points)


def digest(folder) -> str:
    return hashlib.sha256(b"".join(p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file())).hexdigest()


@pytest.mark.parametrize("fmt", ["ply", "pcd", "las", "laz", "bin", "npy"])
def test_frame_formats_read_back(frames, tmp_path, fmt):
    write_frames(tmp_path, frames[:6], fmt)
    sequence = read_input(tmp_path, fps=20.0)
    assert len(sequence) == 6 and sequence.fps == pytest.approx(20.0)
    tolerance = 2e-4 if fmt in ("las", "laz") else 1e-5  # LAS stores 0.1 mm integers; others float32
    for got, want in zip(sequence.frames, frames[:6], strict=True):
        assert got.shape == want.shape
        assert np.abs(got - want).max() < tolerance


def test_sequence_files_and_timestamps(frames, tmp_path):
    import h5py

    counts = np.array([len(f) for f in frames[:5]])
    times = np.array([0.0, 0.05, 0.1, 0.2, 0.25])  # a gap after 0.1 s at 20 Hz
    np.savez(tmp_path / "seq.npz", points=np.concatenate(frames[:5]), counts=counts, timestamps=times)
    with h5py.File(tmp_path / "seq.h5", "w") as f:
        f["points"] = np.stack([fr[:40] for fr in frames[:5]])
    from_npz = read_input(tmp_path / "seq.npz")
    assert from_npz.fps == pytest.approx(20.0) and np.allclose(from_npz.frames[3], frames[3])
    from_h5 = read_input(tmp_path / "seq.h5", fps=10.0)
    assert len(from_h5) == 5 and from_h5.frames[2].shape == (40, 3)
    # timestamps from file names in seconds
    folder = tmp_path / "named"
    folder.mkdir()
    for t, points in zip(times, frames[:5], strict=True):
        np.save(folder / f"{1_690_000_000 + t:.3f}.npy", points)
    named = read_input(folder)
    assert np.allclose(named.timestamps - named.timestamps[0], times, atol=1e-3)


def test_capture_gap_frames_are_flagged(model, frames):
    times = np.concatenate([np.arange(20), np.arange(25, 45)]) / 10.0  # frames 20-24 missing
    sequence = PointSequence(frames[:40], times, [f"f{k}" for k in range(40)], 10.0)
    result = capture_sequence(model, sequence)
    assert result.n_frames == 45
    assert np.flatnonzero(result.flags & FLAG_MISSING).tolist() == [20, 21, 22, 23, 24]
    assert (result.source_frame[20:25] == -1).all() and result.source_frame[25] == 20
    assert np.isfinite(result.joints).all() and result.confidence[20:25].max() == 0.0


def jerk(joints: np.ndarray) -> np.ndarray:
    """(T - 3,) mean third difference magnitude over joints, at frame t + 2 (centred)."""
    return np.linalg.norm(np.diff(joints, n=3, axis=0), axis=-1).mean(1)


def test_blended_windows_have_no_seams(model, frames):
    """Jitter next to window borders is no larger than inside windows; plain concatenation of
    non-overlapping windows shows a seam at the border (the test can tell them apart)."""
    sequence = PointSequence(frames[:64], np.arange(48) / 10.0, [f"f{k}" for k in range(48)], 10.0)
    blended = jerk(capture_sequence(model, sequence).joints)  # the default: stride 16
    cut = jerk(capture_sequence(model, sequence, stride=32, blend="none").joints[: 32 + 16])
    centre = np.arange(len(blended)) + 1.5  # a third difference spans frames t .. t+3
    near_border = np.abs((centre % 16) - 0) < 2  # stride 16: a window starts or ends every 16 frames
    assert blended[near_border].mean() <= 1.25 * blended[~near_border].mean()
    seam = np.abs(centre - 16) < 2  # windows [0, 32) and [16, 48): flat weights change at 16 and 32
    assert cut[seam].mean() > 1.5 * blended[seam].mean()


def read_glb_joints(path) -> np.ndarray:
    """(T, 24, 3) Z-up joint positions from a glb's skin and animation, via pygltflib."""
    import pygltflib
    from scipy.spatial.transform import Rotation

    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()

    def accessor(index: int) -> np.ndarray:
        acc = gltf.accessors[index]
        view = gltf.bufferViews[acc.bufferView]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
        return np.frombuffer(blob, np.float32, acc.count * width, view.byteOffset + (acc.byteOffset or 0)).reshape(
            acc.count, width
        )

    animation = gltf.animations[0]
    tracks = {
        (c.target.node, c.target.path): accessor(animation.samplers[c.sampler].output) for c in animation.channels
    }
    joints = gltf.skins[0].joints
    parent = {child: i for i, node in enumerate(gltf.nodes) for child in (node.children or [])}
    n_frames = len(accessor(animation.samplers[0].input))
    positions = np.zeros((n_frames, 24, 3))
    rotations = np.zeros((n_frames, 24, 3, 3))
    for k, node in enumerate(joints):
        local = Rotation.from_quat(tracks[(node, "rotation")]).as_matrix()
        offset = tracks.get((node, "translation"), np.tile(gltf.nodes[node].translation, (n_frames, 1)))
        if parent.get(node) in joints:
            p = joints.index(parent[node])
            rotations[:, k] = rotations[:, p] @ local
            positions[:, k] = positions[:, p] + np.einsum("tij,tj->ti", rotations[:, p], offset)
        else:
            rotations[:, k], positions[:, k] = local, offset
    return positions @ Y_UP_TO_Z_UP.T


def test_cli_capture_exports_read_back(frames, checkpoint, tmp_path):
    """Folder of .pcd frames -> npz, BVH and glb; BVH (our importer) and glb (pygltflib) give the
    npz's joints back within 1 mm; the input folder is left untouched."""
    source = tmp_path / "pcd"
    write_frames(source, frames, "pcd")
    before = digest(source)
    result = CliRunner().invoke(app, ["capture", str(source), "--out", str(tmp_path / "out"),
                                      "--checkpoint", str(checkpoint), "--meshes", "ply"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert digest(source) == before
    with np.load(tmp_path / "out" / "motion.npz") as data:
        joints, poses, fps = data["joints"], data["poses"], float(data["mocap_framerate"])
    assert joints.shape == (48, 24, 3) and poses.shape == (48, 72) and fps == 10.0
    motion, names = source_motion(tmp_path / "out" / "motion.bvh")
    bvh_joints = motion.positions()[:, [names[n] for n in JOINT_NAMES]]
    assert np.abs(bvh_joints - joints).max() < 1e-3
    assert np.abs(read_glb_joints(tmp_path / "out" / "motion.glb") - joints).max() < 1e-3
    assert len(list((tmp_path / "out" / "motion_meshes").glob("*.ply"))) == 48
    # the written points file is itself a capture input
    assert len(read_input(tmp_path / "out" / "motion_points.npz")) == 48


def test_api_capture_matches_cli_model(frames, checkpoint):
    sequence = PointSequence(frames[:36], np.arange(36) / 10.0, [f"f{k}" for k in range(36)], 10.0)
    loaded = load_model(checkpoint)
    (result,) = capture(sequence, model=loaded)
    again = capture_sequence(loaded, sequence)
    assert np.array_equal(result.poses, again.poses)
    assert result.stats["frames_per_second"] > 0


def test_short_sparse_and_huge_frames(model, frames, rng):
    """A 1-point frame and a 10^6-point frame are handled; a 10-frame sequence is padded."""
    big = frames[5][rng.integers(0, len(frames[5]), 1_000_000)] + rng.normal(0, 0.01, (1_000_000, 3))
    short = [frames[0], frames[1][:1], big] + frames[3:10]
    sequence = PointSequence(short, np.arange(10) / 10.0, [f"f{k}" for k in range(10)], 10.0)
    result = capture_sequence(model, sequence)
    assert result.n_frames == 10 and np.isfinite(result.poses).all()
    assert result.n_points[1] == 1 and result.n_points[2] == 1_000_000
    assert any("padded" in note for note in result.notes)


def test_bad_inputs_name_file_and_frame(frames, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(CaptureInputError, match="no point-cloud frames"):
        read_input(empty)
    with pytest.raises(CaptureInputError, match="no such file"):
        read_input(tmp_path / "absent")
    # truncated binary PCD
    pcd = tmp_path / "pcd"
    write_frames(pcd, frames[:2], "pcd")
    (pcd / "000000.pcd").write_bytes((pcd / "000000.pcd").read_bytes()[:-100])
    with pytest.raises(CaptureInputError, match=r"000000\.pcd.*truncated"):
        read_input(pcd)
    # truncated PLY
    ply = tmp_path / "ply"
    write_frames(ply, frames[:2], "ply")
    (ply / "000001.ply").write_bytes((ply / "000001.ply").read_bytes()[:200])
    with pytest.raises(CaptureInputError, match=r"000001\.ply"):
        read_input(ply)
    # KITTI .bin with 3 columns
    kitti = tmp_path / "bin"
    kitti.mkdir()
    frames[0][:7].astype("<f4").tofile(kitti / "000000.bin")
    with pytest.raises(CaptureInputError, match=r"000000\.bin.*multiple of 4"):
        read_input(kitti)
    # NaN points and wrong column count in .npy
    bad = frames[0].copy()
    bad[3, 1] = np.nan
    nan_dir = tmp_path / "nan"
    nan_dir.mkdir()
    np.save(nan_dir / "000000.npy", frames[0])
    np.save(nan_dir / "000001.npy", bad)
    with pytest.raises(CaptureInputError, match=r"000001\.npy: 1 point\(s\) with NaN/Inf.*row 3"):
        read_input(nan_dir)
    with pytest.raises(CaptureInputError, match=r"frame 0\].*shape \(5, 2\)"):
        np.savez(tmp_path / "cols.npz", points=np.zeros((2, 5, 2)))
        read_input(tmp_path / "cols.npz")
    # non-monotonic timestamps
    stamped = tmp_path / "stamped"
    write_frames(stamped, frames[:3], "npy")
    (stamped / "timestamps.txt").write_text("000000.npy 0.0\n000001.npy 0.2\n000002.npy 0.2\n")
    with pytest.raises(CaptureInputError, match=r"000002\.npy: timestamp 0\.2.*must increase"):
        read_input(stamped)
    # the CLI reports it without a traceback
    result = CliRunner().invoke(app, ["capture", str(stamped), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "must increase" in result.output and "Traceback" not in result.output


def test_read_frame_refuses_unknown_and_pcd_without_xyz(tmp_path):
    path = tmp_path / "x.pcd"
    header = b"VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
    header += b"DATA binary\n"
    path.write_bytes(header + struct.pack("<fff", 1, 2, 3))
    with pytest.raises(CaptureInputError, match=r"x\.pcd: PCD fields \['a', 'b', 'c'\] lack x, y, z"):
        read_frame(path)
    with pytest.raises(CaptureInputError, match="unknown point-cloud format"):
        read_frame(tmp_path / "x.xyz")


def test_crop_tracks_two_people(body_cap):
    """Raw 360-degree scans of two people: two tracks, each crop mostly its own person."""
    scans, instances, gt_joints = two_people_scans(body_cap, n_frames=12)
    sequence = PointSequence(scans, np.arange(12) / 10.0, [f"scan{k}" for k in range(12)], 10.0)
    tracks = track_people(sequence)
    assert len(tracks) == 2
    for track in tracks:
        person = int(np.argmin([np.linalg.norm(track.centres.mean(0) - j[:, 0, :2].mean(0)) for j in gt_joints]))
        own = other = 0
        for frame, cropped in zip(track.frames, track.sequence.frames, strict=True):
            labels = instances[frame][np.isin(scans[frame], cropped).all(1)]
            own += int((labels == person).sum())
            other += int((labels == 1 - person).sum())
        assert own > 200 and other == 0
        assert np.abs(track.centres - gt_joints[person][track.frames, 0, :2]).max() < 0.3


def test_stream_is_causal_and_bounded(model, frames):
    """A frame's streamed pose depends on past frames only; the window never grows."""
    from livehps.capture.stream import StreamCapture

    first, second = StreamCapture(model), StreamCapture(model)
    for k in range(40):
        a = first.push(frames[k], k / 10, k)
        b = second.push(frames[k] if k <= 35 else frames[47 - k], k / 10, k)
        if k == 35:
            assert np.array_equal(a.poses, b.poses)
    assert not np.array_equal(a.poses, b.poses)  # the inputs differ after frame 35
    assert len(first.points) == model.config.window and a.latency_s > 0


@pytest.mark.parametrize("protocol", ["udp", "tcp"])
def test_stream_over_sockets(model, frames, protocol, tmp_path):
    import threading

    from livehps.capture.stream import StreamCapture, send_frames, source_frames

    port = 47_900 + (protocol == "tcp")
    ready = threading.Event()
    received = []

    def serve() -> None:
        capture = StreamCapture(model)
        for frame_id, stamp, points in source_frames(f"{protocol}://127.0.0.1:{port}", 10.0, 3.0, ready):
            received.append((frame_id, stamp, len(points), capture.push(points, stamp, frame_id)))

    thread = threading.Thread(target=serve)
    thread.start()
    ready.wait(5)
    send_frames(frames[:12], port, protocol, fps=100.0)
    thread.join(30)
    assert [r[0] for r in received] == list(range(12))
    assert [r[2] for r in received] == [len(f) for f in frames[:12]]
    assert all(np.isfinite(r[3].joints).all() for r in received)


def test_stream_directory_source_picks_up_new_files(frames, tmp_path):
    import threading

    from livehps.capture.stream import directory_frames

    def writer() -> None:
        for k in range(6):
            np.save(tmp_path / f".{k:04d}.npy", frames[k])  # written under a hidden name, then renamed
            (tmp_path / f".{k:04d}.npy").rename(tmp_path / f"{k:04d}.npy")
            time.sleep(0.05)

    import time

    thread = threading.Thread(target=writer)
    thread.start()
    got = list(directory_frames(tmp_path, fps=20.0, idle_timeout_s=1.0))
    thread.join()
    assert [g[0] for g in got] == list(range(6))
    assert all(np.allclose(g[2], frames[k]) for k, g in enumerate(got))


def test_cli_stream_from_a_folder(frames, checkpoint, tmp_path):
    """--every-frame poses all frames; by default frames that queued up join the window and only
    the newest is posed (bounded latency), the last frame always among the posed."""
    source = tmp_path / "frames"
    write_frames(source, frames[:10], "npy")
    common = ["stream", str(source), "--checkpoint", str(checkpoint), "--idle-timeout", "0.5"]
    result = CliRunner().invoke(app, [*common, "--out", str(tmp_path / "all"), "--every-frame", "--formats", "bvh,glb"])
    assert result.exit_code == 0, result.output
    assert "10 frames posed of 10 received; processing latency median" in result.output
    with np.load(tmp_path / "all" / "stream.npz") as data:
        assert data["poses"].shape == (10, 72) and data["latency_s"].shape == (10,)
        streamed = data["joints"]
    # the streamed poses went through capture's exporters: the BVH and glb skeletons are the joints
    from livehps.capture.export import MANIFEST

    motion, names = source_motion(tmp_path / "all" / "stream.bvh")
    assert np.abs(motion.positions()[:, [names[n] for n in JOINT_NAMES]] - streamed).max() < 1e-3
    assert np.abs(read_glb_joints(tmp_path / "all" / "stream.glb") - streamed).max() < 1e-3
    assert (tmp_path / "all" / MANIFEST).read_text().split() == ["stream.bvh", "stream.glb"]
    again = CliRunner().invoke(app, [*common, "--out", str(tmp_path / "all"), "--formats", "bvh"])
    assert again.exit_code == 2 and "--overwrite" in again.output
    result = CliRunner().invoke(app, [*common, "--out", str(tmp_path / "latest")])
    assert result.exit_code == 0, result.output
    with np.load(tmp_path / "latest" / "stream.npz") as data:
        posed, last = len(data["poses"]), int(data["frame_id"][-1])
    assert f"{posed} frames posed of 10 received" in result.output and 1 <= posed <= 10 and last == 9


@pytest.mark.parametrize("motion_features", [False, True])
def test_stream_fast_path_equals_the_whole_window_run(model, frames, motion_features):
    """Streaming runs the segmenter's per-point head on the new frames only, takes its motion
    features from each frame's distances to the one before, computed once as it arrived, and poses
    the newest frame alone (``infer(frames=...)``): the same pose as segmenting the whole window and
    running the network on it in full, frame after frame, with a segmenter that drops points."""
    from livehps.capture.stream import StreamCapture
    from livehps.models.segmenter import HumanSegmenter, SegmenterConfig, human_probability, keep_human
    from livehps.models.windowing import NO_VERTICES
    from livehps.preprocess import normalise_frame

    torch.manual_seed(1)
    segmenter = HumanSegmenter(SegmenterConfig(window=model.config.window, motion_features=motion_features)).eval()
    window = [normalise_frame(frame, 256) for frame in frames[:32]]
    centred, loc = np.stack([w[0] for w in window]).astype(np.float32), np.stack([w[1] for w in window])
    with torch.no_grad():  # the median point at the threshold: the segmenter keeps about half
        segmenter.logit.bias -= torch.logit(torch.as_tensor(np.median(human_probability(segmenter, centred, loc))))
    model.use_segmenter(segmenter)
    try:
        capture = StreamCapture(model)
        assert len(capture.pairs) == 0
        kept_total = 0
        for k in range(36):
            pose = capture.push(frames[k], k / 10, k)
            pad = capture.length - len(capture.points)
            window_points = np.stack([capture.points[0]] * pad + list(capture.points))
            window_loc = np.stack([capture.loc[0]] * pad + list(capture.loc))
            # the reference: the newest frame segmented from the whole window's probabilities
            probability = human_probability(segmenter, window_points, window_loc)
            points, loc, valid, kept = keep_human(window_points[-1:], window_loc[-1:], np.array([capture.valid[-1]]),
                                                  probability[-1:], segmenter.config.threshold)  # fmt: skip
            newest = capture.segmented[-1]
            np.testing.assert_allclose(newest[0], points[0], atol=1e-6)
            assert len(capture.pairs) == (len(capture.points) if motion_features else 0)
            kept_total += int(kept[0])
            seg_points = np.stack([capture.segmented[0][0]] * pad + [s[0] for s in capture.segmented])
            seg_loc = np.stack([capture.segmented[0][1]] * pad + [s[1] for s in capture.segmented])
            full = model.infer(torch.as_tensor(seg_points)[None], torch.as_tensor(seg_loc, dtype=torch.float32)[None],
                               NO_VERTICES)  # fmt: skip
            np.testing.assert_allclose(pose.poses, full["pose_axis_angle"][0, -1].numpy(), atol=2e-5)
            np.testing.assert_allclose(pose.joints, full["joints"][0, -1].numpy(), atol=2e-5)
            np.testing.assert_allclose(pose.trans, full["trans"][0, -1].numpy(), atol=2e-5)
            np.testing.assert_allclose(pose.betas, full["betas"][0].numpy(), atol=2e-5)
        assert 0 < kept_total < 36 * 250  # the segmenter dropped some points and kept some
    finally:
        model.use_segmenter(None)


@pytest.mark.parametrize("architecture", ["livehps++", "livehps"])
def test_infer_for_some_frames_equals_those_frames_of_the_full_run(model, architecture):
    """LiveHPS++ poses only the asked frames; a model without that (LiveHPS) is sliced after."""
    if architecture != "livehps++":
        torch.manual_seed(0)
        model = build_model(architecture, model_config("small", {}), body=model.body).eval()
    torch.manual_seed(2)
    length = model.config.window
    points, loc = 0.3 * torch.randn(2, length, 256, 3), torch.tensor([6.0, -2.0, 0.9]) + torch.randn(2, 1, 3)
    loc = loc.expand(-1, length, -1) + 0.05 * torch.randn(2, length, 3)
    full = model.infer(points, loc)
    for frames in (slice(-1, None), slice(3, 9)):
        part = model.infer(points, loc, frames=frames)
        for key in ("pose_axis_angle", "pose_6d", "trans", "translation", "joints", "vertices"):
            assert part[key].shape[1] == len(range(model.config.window)[frames])
            torch.testing.assert_close(part[key], full[key][:, frames], atol=2e-5, rtol=0)
        torch.testing.assert_close(part["betas"], full["betas"], atol=2e-5, rtol=0)


def test_mirror_averaging_is_mirror_equivariant_and_on_by_default(model, frames):
    """--mirror blends each window with its run on the scene mirrored across the sensor's x = 0
    plane, mirrored back: the blended answer for the mirrored scene is then exactly the mirror of
    the answer for the scene (left and right swapped, x reflected), which the network alone is not."""
    from livehps.body.skeleton import MIRROR
    from livehps.capture import load_model
    from livehps.models.windowing import REFLECT, run_windows
    from livehps.preprocess import normalise_frame

    centred = [normalise_frame(frame.astype(np.float64), 256) for frame in frames[:40]]
    points = np.stack([c[0] for c in centred]).astype(np.float32)
    loc = np.stack([c[1] for c in centred])
    flip = np.array([-1.0, 1.0, 1.0])
    mirrored_points, mirrored_loc = (points * flip).astype(np.float32), loc * flip

    def mirrored_back(out: dict) -> tuple[np.ndarray, np.ndarray]:
        return REFLECT @ out["rotmat"][:, list(MIRROR)] @ REFLECT, out["pelvis"] * flip

    for averaged, tolerance in ((True, 1e-5), (False, None)):
        plain = run_windows(model, points, loc, mirror=averaged)
        rotmat, pelvis = mirrored_back(run_windows(model, mirrored_points, mirrored_loc, mirror=averaged))
        gap = max(np.abs(rotmat - plain["rotmat"]).max(), np.abs(pelvis - plain["pelvis"]).max())
        if tolerance is None:
            assert gap > 1e-3, gap  # the network alone answers a mirrored scene otherwise
        else:
            assert gap < tolerance, gap
    assert load_model().mirror is True and load_model(mirror=False).mirror is False
