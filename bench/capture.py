"""Capture speed: offline frames/s, the best of 3 runs (target >= 300 for small with capture's
defaults: the shipped segmenter and ``--mirror`` as ``MIRROR_BY_DEFAULT`` says, ``--no-refine``; >= 30
with ``--refine``; the other ``--mirror`` and ``--gate`` settings and ``--no-segment`` reported) and streaming latency
per frame at 20 Hz over UDP on localhost with 1 and 2 torch threads (target p99 <= 50 ms for small;
streaming neither mirrors nor refines), small and paper configs.

Weights do not change the cost: the networks are freshly initialised unless the shipped
checkpoint exists (then small uses it as capture does by default). Input: a 320-frame synthesised
walker among objects. ``python bench/capture.py [CHECKPOINT ...]``: those checkpoints in place of
the shipped one, one after another in this process (a ratio between models: this machine's speed
swings between runs)."""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import numpy as np
import torch

from livehps.body import BodyModel
from livehps.capture import DEFAULT_CHECKPOINT, load_model
from livehps.capture.io import PointSequence
from livehps.capture.pipeline import capture_sequence
from livehps.capture.stream import StreamCapture, latency_summary, latest_frames, send_frames, udp_frames
from livehps.config import from_dict
from livehps.lidar.sensor import load_sensor
from livehps.models import build_model
from livehps.models.refine import Refinement
from livehps.models.segmenter import BodyGate
from livehps.motion.procedural import locomotion
from livehps.scene.config import SynthConfig
from livehps.synth.compose import generate_sequence
from livehps.train.loop import model_config


def walker_frames(body: BodyModel, n_frames: int) -> list[np.ndarray]:
    config = from_dict(SynthConfig, {"frames_per_sequence": n_frames, "distance_m": [6.0, 12.0],
                                     "static": {"count": [1, 2]}, "dynamic": {"count": [0, 1]}})  # fmt: skip
    record = generate_sequence(config, load_sensor("os1-128"), body, [locomotion(7, body, seconds=40)], (9, 0, 0))
    offsets = record["raw_offsets"]
    return [record["raw_points"][offsets[k] : offsets[k + 1]].astype(np.float64) for k in range(n_frames)]


def offline(model, frames: list[np.ndarray], repeats: int = 3) -> float:
    """Frames/s of ``capture_sequence``, the best of ``repeats`` runs: this machine's speed swings
    by up to 2x within minutes (other tenants), and the best run is the one least disturbed."""
    sequence = PointSequence(frames, np.arange(len(frames)) / 10.0, [str(k) for k in range(len(frames))], 10.0)
    capture_sequence(model, PointSequence(frames[:40], sequence.timestamps[:40], sequence.sources[:40], 10.0))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        result = capture_sequence(model, sequence)
        best = min(best, time.perf_counter() - start)
    return result.n_frames / best


def streaming(model, frames: list[np.ndarray], port: int = 47_811, fps: float = 20.0,
              threads: int = 1) -> dict[str, float]:  # fmt: skip
    """End-to-end latency: sender stamps wall-clock time; latency = pose emitted - frame sent.
    Frames that queue up while the network runs join the window; the newest gets the pose.
    ``threads`` torch threads (``livehps stream --threads``); the sender runs in this process."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    capture = StreamCapture(model)
    for points in frames[:5]:  # warm-up
        capture.push(points, 0.0, 0)
    ready = threading.Event()
    latencies = []

    posed = []

    def receive() -> None:
        for batch in latest_frames(udp_frames(port, idle_timeout_s=2.0, ready=ready)):
            for _, _, points in batch[:-1]:
                capture.add(points)
            frame_id, stamp, points = batch[-1]
            capture.push(points, stamp, frame_id)
            latencies.append(time.time() - stamp)
            posed.append(len(batch))

    thread = threading.Thread(target=receive)
    thread.start()
    ready.wait()
    send_frames(frames, port, "udp", fps, wall_clock=True)
    thread.join()
    torch.set_num_threads(previous)
    return latency_summary(latencies) | {"received": sum(posed)}


def main() -> None:
    body = BodyModel()
    torch.manual_seed(0)
    frames = walker_frames(body, 320)
    print(f"input: {len(frames)} frames, median {np.median([len(f) for f in frames]):.0f} points per frame")
    checkpoints = [Path(arg) for arg in sys.argv[1:]] or ([DEFAULT_CHECKPOINT] if DEFAULT_CHECKPOINT.exists() else [])
    for name in [f"small:{path}" for path in checkpoints] or ["small"]:
        run(name, body, frames)
    run("paper", body, frames)


def run(name: str, body: BodyModel, frames: list[np.ndarray]) -> None:
    """One model's figures; ``small:PATH`` is a trained checkpoint."""
    if name.startswith("small:"):
        path = Path(name.split(":", 1)[1])
        shipped = path == DEFAULT_CHECKPOINT
        model = load_model(path, body, refine=False)  # the network alone first; --refine below
        label = "small (shipped checkpoint)" if shipped else f"small ({path})"
        name = "small"
    else:
        model, label = build_model("livehps++", model_config(name), body=body).eval(), name
    options = (
        f"{' --segment' if model.segmenter else ''}{' --gate' if model.gate else ''}"
        f"{' --mirror' if model.mirror else ''} --no-refine"
    )
    target = " (target >= 300)" if name == "small" else ""
    print(f"{label}{options}: offline {offline(model, frames):7.1f} frames/s{target}")
    if name == "small":
        mirror = model.mirror
        model.mirror = not mirror
        print(f"{label} {'--no-mirror' if mirror else '--mirror'}: offline {offline(model, frames):7.1f} frames/s")
        model.mirror = mirror
        if model.segmenter is not None:
            segmenter = model.segmenter
            model.use_segmenter(None)
            print(f"{label} --no-segment: offline {offline(model, frames):7.1f} frames/s")
            model.use_segmenter(segmenter)
            gate = model.gate
            model.gate = None if gate else BodyGate()
            print(f"{label} {'--no-gate' if gate else '--gate'}: offline {offline(model, frames):7.1f} frames/s")
            model.gate = gate
        model.refinement = Refinement()
        print(f"{label} --refine: offline {offline(model, frames):7.1f} frames/s (target >= 30)")
        model.refinement = None
    for threads in (1, 2):
        lat = streaming(model, frames[:200] if name == "small" else frames[:60], threads=threads)
        target = " (target p99 <= 50)" if name == "small" else ""
        print(
            f"{label}: streaming at 20 Hz, {threads} thread(s): median {lat['median_ms']:.1f} ms, p99 "
            f"{lat['p99_ms']:.1f} ms, max {lat['max_ms']:.1f} ms; {lat['frames']} of {lat['received']} frames "
            f"posed{target}"
        )


if __name__ == "__main__":
    main()
