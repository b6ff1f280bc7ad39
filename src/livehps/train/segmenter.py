"""Training the human segmenter (``models/segmenter.py``) on the simulator's per-point labels.

The labels come free with the synthesis: every raw hit of a split records what it hit (human,
ground, object, passer-by, ``lidar/raycast.py``). Each frame's network input is rebuilt from its
raw crop exactly as synthesis and capture build it (FPS to P points, centred), so every sampled
point keeps its label. Windows of L frames, drawn as a function of (seed, step) (an interrupted
run resumed with ``resume`` continues exactly), mirrored left-right half of the time; binary
cross-entropy on the frames that hold a point; AdamW, warm-up then cosine to 10 %.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from livehps.config import CONFIG_ROOT, load_config, named_yaml
from livehps.lidar.raycast import HUMAN
from livehps.models.checkpoint import read_checkpoint, write_atomic
from livehps.models.segmenter import HumanSegmenter, load_segmenter, save_segmenter, segmenter_config
from livehps.preprocess import fill_missing_loc, sample_indices
from livehps.runtime import keep_freed_memory
from livehps.synth.storage import SynthSplit
from livehps.train.config import Stage
from livehps.train.loop import lr_at


@dataclass
class SegmenterTrainConfig:
    model: str = "segmenter-small"  # configs/model/<name>.yaml or a path
    train_data: list[str] = field(default_factory=list)  # <split>.h5 files
    val_data: list[str] = field(default_factory=list)
    batch_size: int = 16
    steps: int = 2400
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 50
    val_every: int = 250
    checkpoint_every: int = 250
    seed: int = 0
    threads: int = 0  # 0: PyTorch's default
    # start from a trained segmenter's weights ("shipped" or a segmenter.pt; "": from scratch); its
    # model config is then the one trained, ``model`` must name the same
    init: str = ""
    # loss weight of a non-human point against a human one's 1 (1: plain cross-entropy); the network
    # pays ~3x more for a kept non-human point than for a dropped human one (docs/model.md "The body gate")
    negative_weight: float = 1.0


@dataclass
class LabelledFrames:
    """Network inputs with per-point labels: points (F, P, 3) centred, loc (F, 3), valid (F,),
    human (F, P) bool; ``starts`` the first frame of every sequence, ``lengths`` their lengths."""

    points: np.ndarray
    loc: np.ndarray
    valid: np.ndarray
    human: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray


def labelled_frames(paths: list[str], n_points: int = 256) -> LabelledFrames:
    """Every frame of the given splits, resampled from its raw crop with its labels."""
    parts = []
    for path in paths:
        split = SynthSplit(path)
        h5 = split.h5
        raw_points, raw_labels, offsets = h5["raw_points"][:], h5["raw_labels"][:], h5["raw_offsets"][:]
        n_frames = len(offsets) - 1
        points = np.zeros((n_frames, n_points, 3), dtype=np.float32)
        loc = np.zeros((n_frames, 3))
        human = np.zeros((n_frames, n_points), dtype=bool)
        valid = offsets[1:] > offsets[:-1]
        for frame in np.flatnonzero(valid):
            raw = raw_points[offsets[frame] : offsets[frame + 1]].astype(np.float64)
            indices = sample_indices(raw, n_points)
            sampled = raw[indices]
            loc[frame] = sampled.mean(0)
            points[frame] = sampled - loc[frame]
            human[frame] = raw_labels[offsets[frame] : offsets[frame + 1]][indices] == HUMAN
        for sequence in range(split.n_sequences):
            frames = slice(split.seq_offsets[sequence], split.seq_offsets[sequence + 1])
            loc[frames] = fill_missing_loc(loc[frames], valid[frames])
        parts.append((points, loc, valid, human, split.seq_offsets))
        split.close()
    base = np.cumsum([0] + [len(p[0]) for p in parts])
    starts = np.concatenate([offsets[:-1] + b for (*_, offsets), b in zip(parts, base, strict=False)])
    lengths = np.concatenate([np.diff(offsets) for *_, offsets in parts])
    return LabelledFrames(*(np.concatenate([p[i] for p in parts]) for i in range(4)), starts, lengths)


def draw_batch(data: LabelledFrames, length: int, batch: int, seed: int, step: int) -> dict[str, torch.Tensor]:
    """``batch`` random windows of ``length`` frames; a function of (seed, step) only."""
    rng = np.random.default_rng([seed, step])
    usable = np.flatnonzero(data.lengths >= length)
    sequences = rng.choice(usable, batch)
    frames = np.stack([data.starts[s] + rng.integers(0, data.lengths[s] - length + 1) + np.arange(length)
                       for s in sequences])  # fmt: skip
    points, loc = data.points[frames].copy(), data.loc[frames].copy()
    mirror = rng.random(batch) < 0.5  # left-right mirror: the same scene seen in a mirror
    points[mirror, ..., 1] *= -1
    loc[mirror, ..., 1] *= -1
    return {"points": torch.as_tensor(points), "loc": torch.as_tensor(loc, dtype=torch.float32),
            "human": torch.as_tensor(data.human[frames]), "valid": torch.as_tensor(data.valid[frames])}  # fmt: skip


def segmentation_loss(logits: torch.Tensor, human: torch.Tensor, valid: torch.Tensor,
                      negative_weight: float = 1.0) -> torch.Tensor:  # fmt: skip
    """Mean binary cross-entropy over the points of frames that hold any, each non-human point's
    term times ``negative_weight``."""
    per_point = F.binary_cross_entropy_with_logits(logits, human.float(), reduction="none")
    if negative_weight != 1.0:
        per_point = per_point * torch.where(human, 1.0, negative_weight)
    return per_point[valid].mean()


@torch.no_grad()
def segmentation_scores(segmenter: HumanSegmenter, data: LabelledFrames, batch: int = 16) -> dict[str, float]:
    """Precision, recall and IoU of the human class at the segmenter's threshold, over every sampled
    point of valid frames (windows of L frames at stride L), and the share of non-human points kept."""
    was_training = segmenter.training
    segmenter.eval()
    length = segmenter.config.window
    windows = [start + offset for start, n in zip(data.starts, data.lengths, strict=True)
               for offset in range(0, n - length + 1, length)]  # fmt: skip
    counts = np.zeros(4)  # true positive, false positive, false negative, non-human points
    for first in range(0, len(windows), batch):
        frames = np.stack([np.arange(w, w + length) for w in windows[first : first + batch]])
        logits = segmenter(torch.as_tensor(data.points[frames]), torch.as_tensor(data.loc[frames], dtype=torch.float32))
        kept = (torch.sigmoid(logits) >= segmenter.config.threshold).numpy()
        human, valid = data.human[frames], data.valid[frames][..., None]
        counts += [(kept & human & valid).sum(), (kept & ~human & valid).sum(), (~kept & human & valid).sum(),
                   (~human & valid).sum()]  # fmt: skip
    segmenter.train(was_training)
    tp, fp, fn, negatives = counts
    return {"precision": tp / max(tp + fp, 1), "recall": tp / max(tp + fn, 1), "iou": tp / max(tp + fp + fn, 1),
            "noise_kept": fp / max(negatives, 1)}  # fmt: skip


def train_segmenter(config: SegmenterTrainConfig, out: Path, resume: bool = False, progress: bool = True,
                    stop_after: int | None = None) -> dict[str, float]:  # fmt: skip
    """Train (or continue, ``resume``) and write ``out/segmenter.pt`` (weights only) at the end;
    ``out/checkpoint.pt`` holds the optimiser and step every ``checkpoint_every`` steps;
    ``stop_after`` ends the process after that many steps (an interruption, for tests)."""
    from tqdm import tqdm

    keep_freed_memory()
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    segmenter = HumanSegmenter(segmenter_config(config.model))
    if config.init:
        start = load_segmenter(None if config.init == "shipped" else config.init)
        if start.config != segmenter.config:
            raise ValueError(f"init {config.init}: a segmenter of another config than {config.model!r}")
        segmenter.load_state_dict(start.state_dict())
    optimizer = torch.optim.AdamW(segmenter.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = out / "checkpoint.pt"
    step = 0
    if resume and checkpoint.exists():
        state = read_checkpoint(checkpoint, ("model", "optimizer", "step"))
        segmenter.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step = int(state["step"])
    data = labelled_frames(config.train_data)
    val = labelled_frames(config.val_data) if config.val_data else None
    log = out / "log.jsonl"
    length = segmenter.config.window
    schedule = Stage("segmenter", config.steps, [], [], config.lr)  # the trainer's warm-up + cosine
    scores: dict[str, float] = {}
    started, first_step = time.perf_counter(), step
    bar = tqdm(total=config.steps, initial=step, disable=not progress, desc="segmenter")
    segmenter.train()
    while step < config.steps:
        batch = draw_batch(data, length, config.batch_size, config.seed, step)
        for group in optimizer.param_groups:
            group["lr"] = lr_at(schedule, step, config.warmup_steps)
        loss = segmentation_loss(segmenter(batch["points"], batch["loc"]), batch["human"], batch["valid"],
                                 config.negative_weight)  # fmt: skip
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(segmenter.parameters(), 1.0)
        optimizer.step()
        step += 1
        bar.update(1)
        bar.set_postfix(loss=f"{loss.item():.4f}")
        record = {"step": step, "loss": loss.item(), "seconds": time.perf_counter() - started}
        if val is not None and (step % config.val_every == 0 or step == config.steps):
            scores = segmentation_scores(segmenter, val)
            record.update({f"val/{k}": v for k, v in scores.items()})
            bar.write(f"step {step}: " + ", ".join(f"{k} {v:.4f}" for k, v in scores.items()))
        with log.open("a") as handle:
            handle.write(json.dumps(record) + "\n")
        if step % config.checkpoint_every == 0 or step == config.steps:
            write_atomic(checkpoint, {"model": segmenter.state_dict(), "optimizer": optimizer.state_dict(),
                                      "step": step, "train_config": asdict(config)}, keep_previous=True)  # fmt: skip
        if stop_after is not None and step - first_step >= stop_after:
            bar.close()
            return {"step": step, "loss": loss.item()}
    bar.close()
    windows_per_s = (step - first_step) * config.batch_size / max(time.perf_counter() - started, 1e-9)
    save_segmenter(out / "segmenter.pt", segmenter.eval(), {"step": step, "train_config": asdict(config)})
    summary = {"step": step, "windows_per_s": windows_per_s, **scores}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def segmenter_train_config(name_or_path: str, overrides: dict | None = None) -> SegmenterTrainConfig:
    return load_config(SegmenterTrainConfig, named_yaml(CONFIG_ROOT / "train", name_or_path, "train config"),
                       overrides)  # fmt: skip
