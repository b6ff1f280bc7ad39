"""Learning curves from a training run's TensorBoard scalars: validation J Err (PS), Ang Err,
Jitter and the KPO's joint error against steps and against wall-clock time, several runs in one
figure. The full-pipeline figures mean something only once the solver has trained (a staged
schedule trains it late); the KPO joints show the earlier stages."""

from __future__ import annotations

from pathlib import Path

import numpy as np

CURVES = (
    ("val/j_err_ps", "J Err (PS) mm"),
    ("val/ang_err", "Ang Err deg"),
    ("val/jitter", "Jitter 10^2 m/s^3"),
    ("val/kpo_joint_error_mm", "KPO joints (global) mm"),
)  # the last: before the solver


def read_scalars(run: str | Path) -> dict[str, np.ndarray]:
    """``run`` (a training output folder or its ``tensorboard`` folder) -> {tag: (N, 3) array of
    (step, seconds since the run's first event, value)}."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    folder = Path(run)
    if (folder / "tensorboard").is_dir():
        folder = folder / "tensorboard"
    if not any(folder.glob("events.out.tfevents.*")):
        raise FileNotFoundError(f"{run}: no TensorBoard event file (a `livehps train --out` folder?)")
    events = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    events.Reload()
    series = {tag: np.array([(e.step, e.wall_time, e.value) for e in events.Scalars(tag)])
              for tag in events.Tags()["scalars"]}  # fmt: skip
    start = min(values[:, 1].min() for values in series.values())
    for values in series.values():
        values[:, 1] -= start
    return series


def plot_curves(runs: dict[str, str | Path], out: Path) -> Path:
    """One PNG: a row per curve (``CURVES``), against steps (left) and wall-clock minutes (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scalars = {name: read_scalars(run) for name, run in runs.items()}
    figure, axes = plt.subplots(len(CURVES), 2, figsize=(10, 3 * len(CURVES)), squeeze=False)
    for row, (tag, label) in enumerate(CURVES):
        for name, series in scalars.items():
            if tag not in series:
                continue
            values = series[tag]
            axes[row, 0].plot(values[:, 0], values[:, 2], marker="o", label=name)
            axes[row, 1].plot(values[:, 1] / 60, values[:, 2], marker="o", label=name)
        axes[row, 0].set_ylabel(label)
        axes[row, 0].set_xlabel("step")
        axes[row, 1].set_xlabel("wall-clock minutes")
        for axis in axes[row]:
            axis.grid(alpha=0.3)
    axes[0, 0].legend()
    figure.suptitle("validation (noisemotion val) during training")
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=90)
    plt.close(figure)
    return out
