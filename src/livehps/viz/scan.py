"""Pictures of synthetic LiDAR data: labelled crops over time, and dataset statistics."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from livehps.lidar.raycast import LABEL_NAMES  # noqa: E402
from livehps.synth.storage import SynthSplit  # noqa: E402

LABEL_COLOURS = {0: "#8c8c8c", 1: "#d62728", 2: "#1f77b4", 3: "#ff7f0e", 4: "#2ca02c"}


def render_sequence(split: SynthSplit, sequence: int, out: str | Path, max_frames: int = 64, fps: float = 10.0) -> Path:
    """Side and top views of a sequence's cropped points, coloured by label, with GT joints (GIF/MP4)."""
    from livehps.viz.motion import video_writer

    out = Path(out)
    writer = video_writer(out, fps)
    length = min(split.sequence_length(sequence), max_frames)
    joints = split.window(sequence, 0, length, keys=("joints",))["joints"]
    frames = [split.raw_frame(sequence, f) for f in range(length)]
    all_points = np.concatenate([f[0] for f in frames] + [joints.reshape(-1, 3)])
    low, high = all_points.min(0), all_points.max(0)
    fig, (side, top) = plt.subplots(1, 2, figsize=(9, 4.5), dpi=90)

    def draw(index: int):
        points, labels, _ = frames[index]
        for ax, (a, b) in ((side, (0, 2)), (top, (0, 1))):
            ax.clear()
            for label, colour in LABEL_COLOURS.items():
                mask = labels == label
                if mask.any():
                    ax.scatter(points[mask, a], points[mask, b], s=3, c=colour, label=LABEL_NAMES[label])
            ax.scatter(joints[index, :, a], joints[index, :, b], s=8, c="k", marker="x", label="GT joints")
            ax.set_xlim(low[a] - 0.2, high[a] + 0.2)
            ax.set_ylim(low[b] - 0.2, high[b] + 0.2)
            ax.set_aspect("equal")
        side.set_title(f"side (x-z)  frame {index}  {len(points)} pts")
        top.set_title("top (x-y)")
        top.legend(loc="upper right", fontsize=6, markerscale=2)

    movie = animation.FuncAnimation(fig, draw, frames=length)
    out.parent.mkdir(parents=True, exist_ok=True)
    movie.save(out, writer=writer)
    plt.close(fig)
    return out


def split_statistics(split: SynthSplit) -> dict[str, np.ndarray]:
    """Per-frame arrays for statistics: distance, n_points, n_human, noise_ratio, label counts."""
    h5 = split.h5
    stats = {key: h5[key][:] for key in ("distance", "n_points", "n_human", "noise_ratio")}
    stats["label_counts"] = np.bincount(h5["raw_labels"][:].astype(np.int64), minlength=len(LABEL_NAMES))
    return stats


def plot_statistics(stats: dict[str, dict[str, np.ndarray]], out: str | Path) -> Path:
    """Points per person vs distance, noise-ratio histogram, label shares, one colour per split."""
    out = Path(out)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=90)
    for name, s in stats.items():
        axes[0].scatter(s["distance"], s["n_human"], s=3, label=name, alpha=0.5)
        axes[1].hist(s["noise_ratio"], bins=20, range=(0, 1), alpha=0.5, label=name)
    totals = sum(s["label_counts"] for s in stats.values())
    axes[2].bar([LABEL_NAMES[i] for i in range(len(totals))], totals / max(totals.sum(), 1))
    axes[0].set(xlabel="distance (m)", ylabel="human points in crop", yscale="log", title="points per person")
    axes[1].set(xlabel="noise ratio (non-human share of crop)", ylabel="frames", title="noise ratio")
    axes[2].set(ylabel="share of cropped points", title="labels")
    axes[2].tick_params(axis="x", rotation=30)
    for ax in axes[:2]:
        ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
