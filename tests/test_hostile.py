"""Hostile and broken inputs: pickles, checkpoints, training that goes non-finite (issue 17)."""

from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse
import torch
from test_model import body32, make_split, sequences, tiny_train_yaml  # noqa: F401  (fixtures)
from typer.testing import CliRunner

from livehps.body.io import BodyModelFileError, load_body_model_data, restricted_pickle_load
from livehps.cli import app
from livehps.data.sources import DatasetFormatError, read_pickle
from livehps.models.checkpoint import CheckpointError, load_checkpoint, model_from_checkpoint


def smpl_dict() -> dict:
    data = load_body_model_data()
    kintree = np.stack([data.parents, np.arange(24)])
    return {"v_template": data.v_template, "shapedirs": data.shapedirs, "J_regressor": data.J_regressor,
            "weights": data.weights, "kintree_table": kintree, "f": data.faces}  # fmt: skip


def peak_rss_mb(code: str) -> tuple[float, str]:
    """Run ``code`` in a fresh interpreter; its peak RSS (MB) and its last output line."""
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss over exec from the (large) test process
    peak = "int(re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read())[1]) / 1024"
    script = f"{code}\nimport re\nprint('RSS', {peak})"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    rss = [float(line.split()[1]) for line in done.stdout.splitlines() if line.startswith("RSS")]
    return (rss[0] if rss else float("inf")), (done.stdout + done.stderr).strip().splitlines()[-2:]


def test_sparse_matrix_with_hostile_indices_is_refused(tmp_path):
    """A csc_matrix whose indices point outside its shape (scipy's toarray would write out of
    bounds): refused with the file named; the CLI exits 2 instead of crashing (rc 139)."""
    raw = smpl_dict()
    matrix = scipy.sparse.csc_matrix(raw["J_regressor"])
    matrix.indices[5] = 10_000_000
    raw["J_regressor"] = matrix
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps(raw, protocol=2))
    with pytest.raises(BodyModelFileError, match=r"evil\.pkl.*inconsistent indptr/indices"):
        load_body_model_data(path)
    done = subprocess.run([sys.executable, "-m", "livehps.cli", "body", "info", "--body-model", str(path)],
                          capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 2 and "Traceback" not in done.stderr and "evil.pkl" in done.stderr
    # the honest sparse matrix loads to the same values
    raw["J_regressor"] = scipy.sparse.csc_matrix(smpl_dict()["J_regressor"])
    path.write_bytes(pickle.dumps(raw, protocol=2))
    assert np.array_equal(load_body_model_data(path).J_regressor, smpl_dict()["J_regressor"])


def test_memory_bombs_in_pickles_stay_small(tmp_path):
    """Zero-itemsize arrays (zero strides), shapes larger than their data, bytes(n): refused
    before anything is allocated (peak RSS of the process measured)."""
    zero_strides = tmp_path / "zero.pkl"
    zero_strides.write_bytes(pickle.dumps({"v_template": np.empty((3_000_000_000,), dtype=np.dtype([]))}, protocol=2))
    blob = pickle.dumps({"a": np.zeros(4)}, protocol=2)
    lying = tmp_path / "lying.pkl"  # the pickled shape (4,) -> (400000000,), the same 32 data bytes
    assert blob.count(b"K\x04\x85") == 1
    lying.write_bytes(blob.replace(b"K\x04\x85", b"J" + (400_000_000).to_bytes(4, "little") + b"\x85"))
    for path, kind in ((zero_strides, "smpl"), (lying, "dataset")):
        loader = "load_body_model_data" if kind == "smpl" else "read_pickle"
        module = "livehps.body.io" if kind == "smpl" else "livehps.data.sources"
        call = f"{loader}(Path({str(path)!r}))"
        code = f"from {module} import {loader}\nfrom pathlib import Path\ntry:\n    {call}\n"
        code += "except ValueError as e:\n    print('refused', e)"
        rss, output = peak_rss_mb(code)
        assert rss < 600, (path.name, rss, output)
        assert any("refused" in line for line in output), output
    result = CliRunner().invoke(app, ["data", "check", f"sloper4d:{lying}"])  # the 3.3 GB dataset-pickle case
    assert result.exit_code == 2 and "ndarray of shape (400000000,)" in result.output
    with pytest.raises(pickle.UnpicklingError, match="bytes"):
        restricted_pickle_load(b"\x80\x02c__builtin__\nbytes\nJ\x00\xe4\x0bT\x85R.", smpl_types=False)  # bytes(1.4e9)


def test_protocol_2_dataset_pickles_with_empty_arrays_load(tmp_path):
    path = tmp_path / "data.pkl"
    record = {"points": np.zeros((0, 3), np.float32), "name": "x", "ids": [np.arange(3)], "empty": b""}
    path.write_bytes(pickle.dumps(record, protocol=2))
    loaded = read_pickle(path)
    assert (
        loaded["points"].shape == (0, 3) and loaded["empty"] == b"" and np.array_equal(loaded["ids"][0], np.arange(3))
    )
    path.write_bytes(pickle.dumps({"x": scipy.sparse.csc_matrix(np.eye(2))}, protocol=2))
    with pytest.raises(DatasetFormatError, match="refusing"):
        read_pickle(path)


@pytest.fixture
def trained(tmp_path, sequences):  # noqa: F811
    """A tiny run folder: checkpoint.pt (step 4), checkpoint.prev.pt (step 3), digests."""
    from livehps.train.loop import train, train_config

    config = train_config(tiny_train_yaml(tmp_path, make_split(tmp_path, sequences), steps=(2, 2)))
    train(config, tmp_path / "run", progress=False)
    return tmp_path / "run", config


def test_broken_checkpoints_are_refused_with_the_previous_offered(trained, tmp_path):
    run, _ = trained
    checkpoint = run / "checkpoint.pt"
    good = checkpoint.read_bytes()
    assert load_checkpoint(checkpoint)["step"] == 4 and load_checkpoint(run / "checkpoint.prev.pt")["step"] == 3
    flipped = bytearray(good)
    middle = slice(len(good) // 2, len(good) // 2 + 64)
    flipped[middle] = bytes(b ^ 0xFF for b in good[middle])  # 64 bytes inverted inside the tensor data
    cases = {"corrupt": (bytes(flipped), r"corrupt.*checkpoint\.prev\.pt \(step 3\) is kept"),
             "truncated": (good[: len(good) // 3], r"corrupt|not a readable checkpoint"),
             "empty": (b"", r"corrupt|not a readable checkpoint")}  # fmt: skip
    for name, (content, message) in cases.items():
        checkpoint.write_bytes(content)
        with pytest.raises(CheckpointError, match=message):
            load_checkpoint(checkpoint)
        result = CliRunner().invoke(app, ["capture", str(tmp_path), "--out", str(tmp_path / name), "--checkpoint",
                                          str(checkpoint)])  # fmt: skip
        assert result.exit_code == 2 and "Traceback" not in result.output, (name, result.output)
    # without a digest file: truncated and empty files still get a named error
    (run / "checkpoint.pt.sha256").unlink()
    checkpoint.write_bytes(good[:1000])
    with pytest.raises(CheckpointError, match=r"checkpoint\.pt: not a readable checkpoint"):
        load_checkpoint(checkpoint)
    # a key missing, weights of the wrong shape
    state = torch.load(run / "checkpoint.prev.pt", weights_only=True)
    torch.save({k: v for k, v in state.items() if k != "model_config"}, tmp_path / "nokey.pt")
    with pytest.raises(CheckpointError, match=r"nokey\.pt: not a livehps checkpoint \(missing \['model_config'\]\)"):
        load_checkpoint(tmp_path / "nokey.pt")
    first = next(iter(state["model"]))
    state["model"][first] = torch.zeros(3, 1, 7)
    torch.save(state, tmp_path / "shape.pt")
    with pytest.raises(CheckpointError, match=r"shape\.pt: weights do not fit a livehps\+\+ model"):
        model_from_checkpoint(tmp_path / "shape.pt")


def test_non_finite_loss_stops_training_and_keeps_the_last_good_checkpoint(trained, monkeypatch):
    from livehps.train import loop

    run, config = trained
    before = load_checkpoint(run / "checkpoint.pt")
    config.stages[-1].steps = 4  # two more steps than the finished run
    real = loop.step_losses
    calls = {"n": 0}

    def poisoned(*args, **kwargs):
        losses = real(*args, **kwargs)
        calls["n"] += 1
        return {name: value * float("nan") for name, value in losses.items()} if calls["n"] == 2 else losses

    monkeypatch.setattr(loop, "step_losses", poisoned)
    with pytest.raises(loop.TrainingError, match=r"step 6 \(all\): non-finite loss.*last good checkpoint"):
        loop.train(config, run, resume=True, progress=False)
    after = load_checkpoint(run / "checkpoint.pt")
    assert after["step"] == 5 and before["step"] == 4
    assert all(torch.isfinite(value).all() for value in after["model"].values() if value.is_floating_point())


def test_outputs_checked_before_work_atomic_and_never_stale(tmp_path, monkeypatch):
    """--out a file, unwritable, --meshes foo: exit 2 before the capture runs; an earlier run's
    outputs are refused without --overwrite and removed with it; an interrupted export leaves
    no file behind (exit 130, one line)."""
    from livehps.capture import export

    frames = tmp_path / "frames"
    frames.mkdir()
    rng = np.random.default_rng(0)
    for k in range(40):
        np.save(frames / f"{k:06d}.npy", rng.normal([6, 0, 0.9], [0.2, 0.2, 0.5], (300, 3)))
    (tmp_path / "afile").write_text("x")
    runner = CliRunner()

    def capture(out, *options):
        return runner.invoke(app, ["capture", str(frames), "--out", str(out), *options])

    for out, options, message in ((tmp_path / "afile", (), "is a file"),
                                  (tmp_path / "afile" / "sub", (), "cannot write into this folder"),
                                  (tmp_path / "o", ("--meshes", "foo"), "known mesh formats")):  # fmt: skip
        result = capture(out, *options)
        assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output, result.output
        assert "frames at" not in result.output  # refused before reading and capturing
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())
    first = capture(tmp_path / "run", "--meshes", "ply")
    assert first.exit_code == 0, first.output
    assert (tmp_path / "run" / "motion_meshes").is_dir() and (tmp_path / "run" / "motion.glb").exists()
    again = capture(tmp_path / "run", "--formats", "npz")
    assert again.exit_code == 2 and "earlier run's outputs" in again.output
    replaced = capture(tmp_path / "run", "--formats", "npz", "--overwrite")
    assert replaced.exit_code == 0, replaced.output
    names = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert names == ["motion.npz", "motion_points.npz", "outputs.txt"], names  # no stale glb, bvh, meshes

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(export, "save_glb", interrupted)
    monkeypatch.setitem(export.EXPORTERS, "glb", (interrupted, ".glb"))
    result = capture(tmp_path / "cut")
    assert result.exit_code == 130 and "interrupted" in result.output
    assert sorted(p.name for p in (tmp_path / "cut").iterdir()) == []


def frame_messages(count: int, rng, start: float = 0.0, step: float = 0.1) -> list[bytes]:
    from livehps.capture.stream import encode_frame

    return [encode_frame(rng.normal([6, 0, 0.9], 0.3, (200, 3)), start + k * step, k) for k in range(count)]


def test_tcp_stream_resynchronises_and_counts_what_it_skips():
    """Garbage between messages, a header declaring 2^31 points (nothing allocated for it), NaN
    points, a cut-off message: every good frame comes out, the rest is counted."""
    import struct

    from livehps.capture.stream import HEADER, MAGIC, StreamStats, decode_frame, encode_frame, tcp_messages

    rng = np.random.default_rng(0)
    good = frame_messages(6, rng)
    nan_points = rng.normal(size=(10, 3))
    nan_points[3] = np.nan
    stream = (b"junk!" + good[0] + HEADER.pack(MAGIC, 9, 0.0, 2**31) + good[1] + b"\x00" * 100 + good[2]
              + encode_frame(nan_points, 0.5, 77) + good[3] + good[4] + good[5][:-7])  # fmt: skip
    stats = StreamStats()
    chunks = [stream[k : k + 997] for k in range(0, len(stream), 997)]  # messages split across reads
    frames, bad = [], 0
    for message in tcp_messages(iter(chunks), stats):
        try:
            frames.append(decode_frame(message, "tcp"))
        except ValueError:
            bad += 1
    assert [f[0] for f in frames] == [0, 1, 2, 3, 4] and bad == 1
    assert stats.dropped["headers declaring too many points"] == 1 and stats.dropped["messages cut off at the end"] == 1
    assert stats.dropped["byte runs without the magic"] >= 2
    with pytest.raises(ValueError, match="shorter than the header"):
        decode_frame(struct.pack("<4s", MAGIC), "udp")


def test_udp_and_folder_streams_skip_bad_messages_and_keep_every_good_frame(tmp_path):
    import socket
    import threading

    from livehps.capture.stream import UDP_MAX_POINTS, StreamStats, encode_frame, source_frames

    rng = np.random.default_rng(1)
    good = frame_messages(8, rng, start=10.0, step=-0.1)  # decreasing timestamps: kept, rate from --fps
    huge = encode_frame(np.full((4, 3), 3e38, np.float32), 0.0, 99)
    bad = [b"LHP", b"XXXX" + good[0][4:], good[1][:-12], huge, encode_frame(np.zeros((UDP_MAX_POINTS, 3)), 0, 98)[:50]]
    port = 47_950
    stats = StreamStats()
    ready = threading.Event()
    received = []
    reader = threading.Thread(target=lambda: received.extend(source_frames(f"udp://127.0.0.1:{port}", 10.0, 1.5,
                                                                           ready, stats=stats)))  # fmt: skip
    reader.start()
    ready.wait(5)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
        for k, message in enumerate(good):
            client.sendto(message, ("127.0.0.1", port))
            if k < len(bad):
                client.sendto(bad[k], ("127.0.0.1", port))
    reader.join(10)
    assert [frame_id for frame_id, _, _ in received] == list(range(8))
    assert sum(stats.dropped.values()) == len(bad), stats.dropped
    # a folder with a stray unreadable file between frames
    folder = tmp_path / "live"
    folder.mkdir()
    for k in range(4):
        np.save(folder / f"{2 * k:04d}.npy", rng.normal(size=(50, 3)))
    (folder / "0003.npy").write_bytes(b"not a numpy file")
    stats = StreamStats()
    frames = list(source_frames(str(folder), 10.0, 0.5, stats=stats))
    assert len(frames) == 4 and stats.dropped["unreadable files"] == 1


def test_cli_stream_writes_its_result_on_sigterm(tmp_path):
    """``livehps stream`` killed with SIGTERM mid-stream: exit 130, one line, and stream.npz holds
    the frames posed so far; the decreasing clock gives a positive frame rate."""
    import signal
    import socket
    import time

    port = 47_960
    process = subprocess.Popen([sys.executable, "-m", "livehps.cli", "stream", f"udp://127.0.0.1:{port}", "--out",
                                str(tmp_path / "s"), "--idle-timeout", "60", "--every-frame"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    rng = np.random.default_rng(2)
    messages = frame_messages(400, rng, start=100.0, step=-0.05)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
        deadline = time.time() + 60
        sent = 0
        while time.time() < deadline and sent < len(messages):
            client.sendto(messages[sent], ("127.0.0.1", port))  # lost while the CLI starts: fine
            sent += 1
            time.sleep(0.05)
            if (tmp_path / "s" / "stream.npz").exists() and sent > 150:
                break
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    saved = np.load(tmp_path / "s" / "stream.npz")
    assert 1 <= len(saved["poses"]) <= sent and saved["mocap_framerate"] > 0
    assert np.isfinite(saved["poses"]).all()
