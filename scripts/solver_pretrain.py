"""Issue 14's first candidate: the SMPL solver trained on body-model samples alone (no ray casting).

Windows of 32 frames are cut from the training clips of a synth config (the same clips, split by
clip group, that ``livehps synth`` would give train: CMU subject 01 and the test and ood groups
never enter), each with a random heading about the vertical and a random shape (the synthesis'
``sample_betas``). The body model gives their joints; the solver reads them with noise added (a
per-window scale drawn in [0, ``--noise``] m: i.i.d. per joint and frame, plus half of it as a
per-joint offset held over the window, the shape of the KPO joints' error) and the pelvis as its
translation, and a frame feature of zeros (there are no points). It trains on the smpl stage's
losses (rotations, SMPL joints, every 8th vertex, shape). Only the two solver blocks train; the
model is otherwise the ``--checkpoint``'s (the shipped one by default), saved whole so that
``bench/error_budget.py --solver PATH`` can score its solver beside the shipped one.
``--noise-from TRAIN.h5``: the noise is the shipped network's own KPO error instead, windows of it
measured on that training split (``kpo_residuals``).

    .venv/bin/python scripts/solver_pretrain.py --out runs/solver_pretrain/solver.pt \\
        --clips ../shared/mocap/cmu --everyday 120 --minutes 20
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from livehps.body import BodyModel
from livehps.capture import DEFAULT_CHECKPOINT, load_model
from livehps.models import frames
from livehps.models.blocks import SolverBlock
from livehps.models.checkpoint import model_from_checkpoint, save_model
from livehps.models.segmenter import segment_inputs
from livehps.motion.ops import resample, sample_betas
from livehps.preprocess import fill_missing_loc
from livehps.rotations import axis_angle_to_matrix, matrix_to_rot6d
from livehps.synth.run import config_splits, load_synth_config
from livehps.synth.storage import SynthSplit
from livehps.train.loop import set_trainable
from livehps.train.losses import LossWeights, network_losses


def training_clips(config_name: str, clips: list[str], everyday: int, body: BodyModel, length: int,
                   fps: float) -> list[np.ndarray]:  # fmt: skip
    """The train split's clips of ``config_name`` as (T, 24, 3) axis-angle poses at ``fps`` (the
    scans' rate), those of at least ``length`` frames."""
    config = load_synth_config(config_name, {"everyday_clips": everyday})
    config.clips = config.clips + [str(Path(c).resolve()) for c in clips]
    poses = [resample(clip, fps).poses for clip in config_splits(config, body)["train"]]
    return [pose for pose in poses if len(pose) >= length]


@torch.no_grad()
def kpo_residuals(path: Path, length: int, max_windows: int) -> torch.Tensor:
    """(W, L, 24, 3) the shipped network's KPO joints minus the GT joints, root-relative, in the
    network's sensor frame (x along the line of sight), over up to ``max_windows`` non-overlapping
    windows of a (training) split, behind the shipped segmenter: its own error, to add as noise."""
    model = load_model(mirror=False)
    split, residuals = SynthSplit(path), []
    for sequence in range(split.n_sequences):
        n_frames = split.sequence_length(sequence)
        window = split.window(sequence, 0, n_frames, ("points", "loc", "valid", "joints", "n_human"))
        loc = fill_missing_loc(window["loc"], window["valid"])
        points, loc, _ = segment_inputs(model, window["points"], loc, window["valid"])
        for start in range(0, n_frames - length + 1, length):
            if (window["n_human"][start : start + length] == 0).any():
                continue
            cut = slice(start, start + length)
            inputs = model.solver_inputs(torch.as_tensor(points[None, cut], dtype=torch.float32),
                                         torch.as_tensor(loc[None, cut], dtype=torch.float32))  # fmt: skip
            gt = torch.as_tensor(window["joints"][None, cut], dtype=torch.float32)
            gt = frames.rotate_points(gt, inputs["to_world"].transpose(1, 2))
            kpo = inputs["joints_kpo"]
            residuals.append((kpo - kpo[:, :, :1]) - (gt - gt[:, :, :1]))
        if len(residuals) >= max_windows:
            break
    return torch.cat(residuals)[:max_windows]


def sample_batch(clips: list[np.ndarray], body: BodyModel, batch: int, length: int, noise_m: float,
                 rng: np.random.Generator, vertex_ids: torch.Tensor,
                 residuals: torch.Tensor | None = None) -> tuple[dict, dict]:  # fmt: skip
    """(solver inputs, targets) of ``batch`` random windows (see the module docstring); with
    ``residuals``, each window's noise is a random window of them instead (``kpo_residuals``: the
    window's heading then stands for its heading relative to the sensor)."""
    poses = []
    for _ in range(batch):
        clip = clips[rng.integers(len(clips))]
        start = rng.integers(len(clip) - length + 1)
        poses.append(clip[start : start + length])
    poses = torch.as_tensor(np.stack(poses), dtype=torch.float32)  # (B, L, 24, 3)
    heading = torch.as_tensor(rng.uniform(-np.pi, np.pi, batch), dtype=torch.float32)
    turn = torch.zeros(batch, 3)
    turn[:, 2] = heading  # about the world's vertical (Z up)
    rotations = axis_angle_to_matrix(poses)
    rotations[:, :, 0] = axis_angle_to_matrix(turn)[:, None] @ rotations[:, :, 0]
    betas = torch.as_tensor(np.stack([sample_betas(rng, body.n_betas) for _ in range(batch)]), dtype=torch.float32)
    frames = batch * length
    with torch.no_grad():
        posed = body(rotations.reshape(frames, 24, 3, 3), betas[:, None].expand(-1, length, -1).reshape(frames, -1),
                     torch.zeros(frames, 3), vertex_ids)  # fmt: skip
    joints = posed.joints.view(batch, length, 24, 3)
    scale = torch.as_tensor(rng.uniform(0.0, noise_m, (batch, 1, 1, 1)), dtype=torch.float32)
    generator = torch.Generator().manual_seed(int(rng.integers(2**31)))
    noisy = joints + scale * (torch.randn(joints.shape, generator=generator)
                              + 0.5 * torch.randn(batch, 1, 24, 3, generator=generator))  # fmt: skip
    if residuals is not None:
        noisy = joints + residuals[torch.as_tensor(rng.integers(len(residuals), size=batch))]
    inputs = {"joints": noisy, "translation": noisy[:, :, 0]}
    targets = {
        "joints": joints, "rot6d": matrix_to_rot6d(rotations), "betas": betas,
        "vertices": posed.vertices.view(batch, length, -1, 3), "has_human": torch.ones(batch, length, dtype=torch.bool),
    }  # fmt: skip
    return inputs, targets


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT,
                        help="the model kept (architecture, tracker, NVP, KPO); its solver starts fresh")  # fmt: skip
    parser.add_argument("--synth-config", default="noisemotion")
    parser.add_argument("--clips", nargs="*", default=[])
    parser.add_argument("--everyday", type=int, default=120)
    parser.add_argument("--minutes", type=float, default=20.0)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--noise", type=float, default=0.06, help="largest joint noise scale (m)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fps", type=float, default=10.0, help="the scans' frame rate (Hz)")
    parser.add_argument(
        "--noise-from", type=Path, help="a training split: the shipped network's own KPO error as noise"
    )
    parser.add_argument("--noise-windows", type=int, default=2000)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(2)
    rng = np.random.default_rng(args.seed)
    body = BodyModel()
    model = model_from_checkpoint(args.checkpoint, body)
    config = model.config
    model.rotation = SolverBlock(config, 6, pooled=False)  # fresh, seeded
    model.shape = SolverBlock(config, body.n_betas, pooled=True)
    parameters = set_trainable(model, ["rotation", "shape"])
    optimizer = torch.optim.AdamW(parameters, lr=args.lr)
    length, vertex_ids = config.window, torch.arange(0, body.n_vertices, 8)
    clips = training_clips(args.synth_config, args.clips, args.everyday, body, length, args.fps)
    print(f"{len(clips)} training clips, {sum(len(c) for c in clips)} frames")
    residuals = kpo_residuals(args.noise_from, length, args.noise_windows) if args.noise_from else None
    if residuals is not None:
        print(f"noise: the KPO's error over {len(residuals)} windows of {args.noise_from}, "
              f"{1000 * float(residuals.norm(dim=-1).mean()):.1f} mm a joint")  # fmt: skip
    weights, started, step, log = LossWeights(), time.perf_counter(), 0, []
    deadline = started + 60 * args.minutes
    while time.perf_counter() < deadline:
        inputs, targets = sample_batch(clips, body, args.batch, length, args.noise, rng, vertex_ids, residuals)
        feature = torch.zeros(args.batch, length, config.feature_dim)
        out = model.solve(inputs["joints"], inputs["translation"], feature, vertex_ids)
        losses = network_losses(out, targets, targets["vertices"], weights, {"smpl"}, None)
        loss = sum(losses.values())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        step += 1
        if step % 100 == 0:
            seconds, value = time.perf_counter() - started, float(loss.detach())
            log.append((step, seconds, value))
            print(f"step {step}: {step * args.batch} windows, {seconds:.0f} s, loss {value:.3f}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    settings = {key: str(value) if isinstance(value, Path) else value for key, value in vars(args).items()}
    save_model(args.out, model, "livehps++", body, extra={"solver_pretrain": settings | {"steps": step}, "log": log})
    print(f"{step} steps, {step * args.batch} windows -> {args.out}")


if __name__ == "__main__":
    main()
