"""Broken inputs get one line naming the file and the problem (issue 17, items 2, 6, 7, 8)."""

from __future__ import annotations

import pickle
import zipfile

import numpy as np
import pytest
from test_sources import body_s, freemotion_fixture, walk  # noqa: F401  (fixtures)
from typer.testing import CliRunner

from livehps.capture.io import CaptureInputError, PointSequence, read_input
from livehps.capture.pipeline import split_at_gaps
from livehps.cli import app
from livehps.data.sources import DatasetFormatError, load_source
from livehps.files import ArrayFileError, npz_arrays
from livehps.motion.bvh import parse_bvh
from livehps.motion.clip import MotionFileError

BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.033333
0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 0 0 0
"""


@pytest.mark.parametrize(
    "change, message",
    [
        (("Frame Time: 0.033333", "Frame Time: 0"), r"'Frame Time: 0' s is not a frame period"),
        (("Frames: 2", "Frames: 0"), r"'Frames: 0': a clip needs at least one frame"),
        (("Frames: 2", "Frames: -3"), r"'Frames: -3'"),
        (("OFFSET 0 10 0", "OFFSET 0 0 0"), r"every OFFSET is zero"),
        (
            ("Zrotation Xrotation Yrotation\n    End", "Zrotation Xrotation Wobble\n    End"),
            r":9: unknown channel 'wobble'",
        ),
        (
            (
                "ROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6",
                "CHANNELS 6 Xposition\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6",
            ),
            r":2: CHANNELS before ROOT",
        ),
    ],
)
def test_broken_bvh_files_name_line_and_problem(tmp_path, change, message):
    path = tmp_path / "clip.bvh"
    text = BVH.replace(*change)
    if change[0] == "OFFSET 0 10 0":
        text = BVH.replace("OFFSET 0 10 0", "OFFSET 0 0 0")
    assert text != BVH
    path.write_text(text)
    with pytest.raises(MotionFileError, match=message):
        parse_bvh(path)
    result = CliRunner().invoke(app, ["motion", "info", str(path)])
    assert result.exit_code == 2 and "Traceback" not in result.output and "clip.bvh" in result.output


@pytest.mark.parametrize("command", ["build", "coverage"])
def test_an_unknown_everyday_generator_version_is_refused_by_name(tmp_path, command):
    args = ["--out", str(tmp_path)] if command == "build" else ["--leave-one-out", "deepmimic_*"]
    result = CliRunner().invoke(app, ["motion", command, *args, "--everyday", "1", "--everyday-version", "9"])
    assert result.exit_code == 2 and "unknown --everyday-version 9; one of 4, 5" in result.output
    assert "Traceback" not in result.output and not list(tmp_path.iterdir())


def test_npz_decompression_bomb_is_refused_before_it_inflates(tmp_path):
    """A few MB of zeros declaring 8 GiB: refused from the member headers, no allocation."""
    import resource

    bomb = tmp_path / "bomb.npz"
    header = {"descr": "<f8", "fortran_order": False, "shape": (1 << 30,)}
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        with archive.open("points.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_1_0(member, header)
            chunk = bytes(1 << 24)
            for _ in range(8):  # 128 MB of zeros written; the header declares 8 GiB
                member.write(chunk)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(ArrayFileError, match=r"bomb\.npz: member 'points\.npy' takes the archive past 2 GiB"):
        npz_arrays(bomb)
    with pytest.raises(CaptureInputError, match="decompression bomb"):
        read_input(bomb)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # KiB: nothing inflated
    result = CliRunner().invoke(app, ["render", str(bomb), "--out", str(tmp_path / "r.gif")])
    assert result.exit_code == 2 and "bomb.npz" in result.output and "Traceback" not in result.output
    np.savez(tmp_path / "pickled.npz", x=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ArrayFileError, match="holds Python objects"):
        npz_arrays(tmp_path / "pickled.npz")


def test_render_of_a_result_without_joints_names_what_is_missing(tmp_path):
    np.savez(tmp_path / "motion.npz", poses=np.zeros((3, 72)))
    result = CliRunner().invoke(app, ["render", str(tmp_path / "motion.npz"), "--out", str(tmp_path / "m.gif")])
    assert result.exit_code == 2 and "not a livehps capture result (no trans, betas, joints" in result.output


def test_long_gaps_split_a_recording_into_segments(tmp_path):
    """A timestamp at 1e7 s (or a clock jump of 1e5 s) makes segments, not a grid of 1e8 slots."""
    rng = np.random.default_rng(0)
    frames = [rng.normal([6, 0, 0.9], 0.3, (200, 3)) for _ in range(12)]
    times = np.r_[np.arange(6) * 0.1, 1e5 + np.arange(5) * 0.1, 1e7]
    sequence = PointSequence(frames, times, [f"f{k}" for k in range(12)], 10.0)
    segments = split_at_gaps(sequence)
    assert [len(s) for s in segments] == [6, 5, 1]
    assert "after a gap of 1e+05 s" in segments[1].notes[-1]
    np.savez(tmp_path / "jump.npz", points=np.stack(frames), timestamps=times)
    checkpoint_free = CliRunner().invoke(app, ["capture", str(tmp_path / "jump.npz"), "--out", str(tmp_path / "o"),
                                               "--formats", "npz"])  # fmt: skip
    assert checkpoint_free.exit_code == 0, checkpoint_free.output
    written = sorted(p.name for p in (tmp_path / "o").glob("motion_segment_*[0-9].npz"))
    assert written == ["motion_segment_1.npz", "motion_segment_2.npz", "motion_segment_3.npz"]
    result = CliRunner().invoke(app, ["capture", str(tmp_path / "jump.npz"), "--out", str(tmp_path / "p"),
                                      "--stride", "-5"])  # fmt: skip
    assert result.exit_code == 2 and "--stride" in result.output


def test_crop_survives_empty_frames_and_degenerate_frames_get_no_confidence(body_s):  # noqa: F811
    from scenes import two_people_scans

    from livehps.capture import capture, load_model

    scans, _, _ = two_people_scans(body_s, n_frames=12)
    scans[4] = np.zeros((0, 3))  # the driver dropped one sweep
    sequence = PointSequence(scans, np.arange(12) / 10.0, [f"scan{k}" for k in range(12)], 10.0)
    model = load_model(body=body_s)
    results = capture(sequence, model=model, crop=True)
    assert len(results) == 2 and all(r.n_frames == 12 for r in results)
    frames = [np.random.default_rng(k).normal([6, 0, 0.9], 0.3, (300, 3)) for k in range(34)]
    frames[10] = np.repeat(frames[10][:1], 300, 0)  # 300 copies of one point
    (result,) = capture(PointSequence(frames, np.arange(34) / 10.0, [f"f{k}" for k in range(34)], 10.0), model=model)
    assert result.confidence[10] < 0.05 < result.confidence[9] and result.flags[10] & 4
    assert result.n_points[10] == 300  # the input's own count is reported unchanged


def test_data_check_names_file_key_and_sizes(tmp_path, walk):  # noqa: F811
    freemotion_fixture(tmp_path / "ok.pkl", walk)
    frames = pickle.loads((tmp_path / "ok.pkl").read_bytes())
    frames[2]["gt"] = frames[2]["gt"][:71]
    (tmp_path / "gt71.pkl").write_bytes(pickle.dumps(frames))
    frames = pickle.loads((tmp_path / "ok.pkl").read_bytes())
    for frame in frames:
        frame["shape"] = frame["shape"][:3]
    (tmp_path / "betas3.pkl").write_bytes(pickle.dumps(frames))
    cases = {"gt71.pkl": r"gt71\.pkl\[2\] \(motion m0\): 'gt' has 71 values, expected 72",
             "betas3.pkl": r"betas3\.pkl\[0\]: 'shape' has 3 values, expected 10 or more"}  # fmt: skip
    for name, message in cases.items():
        with pytest.raises(DatasetFormatError, match=message):
            load_source(f"freemotion:{tmp_path / name}", None)
        result = CliRunner().invoke(app, ["data", "check", f"freemotion:{tmp_path / name}"])
        assert result.exit_code == 2 and "Traceback" not in result.output
    (tmp_path / "nm").mkdir()
    np.save(tmp_path / "nm" / "view0.npy", np.array({"points": [np.zeros(7)], "trans": np.zeros((1, 3))}, dtype=object),
            allow_pickle=True)  # fmt: skip
    result = CliRunner().invoke(app, ["data", "check", f"noisemotion:{tmp_path / 'nm'}"])
    assert result.exit_code == 2 and "Traceback" not in result.output and "view0.npy" in result.output


def test_crop_of_long_full_sweep_recordings_does_not_hold_the_sweeps(tmp_path, body_s):  # noqa: F811
    """``capture --crop`` of a bag of full sweeps read frame by frame (``LIVEHPS_EAGER_MB=0``, the
    path of recordings above 256 MB) peaks lower than holding every sweep, by most of their size
    (peak RSS of the capture process measured; the lower of two runs per mode, since one run in
    a few read ~150 MB higher on a 2026-12-20 host whichever the mode); ``bench/crop_memory.py``
    has the long runs."""
    import os
    import subprocess
    import sys

    from scenes import two_people_scans
    from test_recordings import write_bag

    scans, _, _ = two_people_scans(body_s, n_frames=90)
    write_bag(tmp_path / "sweeps.bag", 1, scans, "float32, intensity, padded")
    peaks = {}
    for run, (mode, eager_mb) in enumerate((("frame by frame", "0"), ("all in memory", "100000")) * 2):
        command = [sys.executable, "-m", "livehps.cli", "capture", str(tmp_path / "sweeps.bag"), "--crop",
                   "--out", str(tmp_path / f"{eager_mb}-{run}"), "--formats", "npz"]  # fmt: skip
        wrapper = "import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]); "
        wrapper += "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(r.returncode)"
        done = subprocess.run([sys.executable, "-c", wrapper, *command], capture_output=True, text=True,
                              env=os.environ | {"LIVEHPS_EAGER_MB": eager_mb})  # fmt: skip
        assert done.returncode == 0, done.stderr[-2000:]
        peak = int(done.stdout.strip().splitlines()[-1]) / 1024
        peaks[mode] = min(peaks.get(mode, peak), peak)
    sweeps_mb = sum(s.nbytes for s in scans) / 2**20
    assert peaks["all in memory"] - peaks["frame by frame"] > 0.5 * sweeps_mb, (peaks, sweeps_mb)
