"""``livehps ablate``: train and evaluate the Table 2 variants and the window-size study.

Every variant trains with the same train config (the budget) and only its ``model_overrides``
differ. A variant without a guidance network has no guidance stage and no distillation term; one
without NVP/KPO has no ``nvp_kpo`` stage: the steps of a dropped stage go to the fine-tuning
stage, so every variant gets the same number of optimiser steps (equal budget).
"""

from __future__ import annotations

import copy
import json
from dataclasses import asdict
from pathlib import Path

from livehps.eval.evaluate import evaluate_detailed
from livehps.eval.report import COLUMNS, split_label
from livehps.synth.storage import SynthSplit
from livehps.train.config import TrainConfig
from livehps.train.loop import model_config, model_from_checkpoint, train

VARIANTS: dict[str, dict] = {
    "full": {},
    "w/o TBT": {"normalisation": "frame", "use_guidance": False},
    "w/o NVP+KPO": {"optimizer": "none"},
    "frame-wise norm.": {"normalisation": "frame"},
    "sequence-wise norm.": {"normalisation": "sequence"},
    "short-term optimizer": {"optimizer": "short"},
    "long-term optimizer": {"optimizer": "long"},
    "Average translation": {"translation": "average"},
    "LIP translation": {"translation": "lip"},
    "LiveHPS translation": {"translation": "livehps"},
}
WINDOW_SIZES = (1, 4, 8, 16, 32)  # KPO candidate window (frames), the paper's window-size study


def variant_config(base: TrainConfig, overrides: dict) -> TrainConfig:
    """``base`` with the variant's model overrides and its stages adapted (module docstring)."""
    config = copy.deepcopy(base)
    config.model_overrides = {**config.model_overrides, **overrides}
    no_guidance = overrides.get("use_guidance") is False
    no_optimizer = overrides.get("optimizer") == "none"
    dropped = 0
    stages = []
    for stage in config.stages:
        if (no_guidance and stage.losses == ["guidance"]) or (no_optimizer and set(stage.losses) <= {"nvp", "kpo"}):
            dropped += stage.steps
            continue
        stage.losses = [
            t
            for t in stage.losses
            if not (no_guidance and t == "distill") and not (no_optimizer and t in ("nvp", "kpo"))
        ]
        stage.train = [
            m
            for m in stage.train
            if not (no_guidance and m == "guidance") and not (no_optimizer and m in ("velocity", "optimizer"))
        ]
        stages.append(stage)
    stages[-1].steps += dropped
    config.stages = stages
    return config


def slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_").lower()


def run_ablation(base: TrainConfig, test_data: list[str], out: Path, variants: list[str] | None = None,
                 window_sizes: tuple[int, ...] = (), body=None, progress: bool = True) -> dict[str, dict]:  # fmt: skip
    """Train (or resume) each variant under ``out/<variant>/`` and evaluate it on ``test_data``;
    writes ``ablation.md`` and ``ablation.json`` after every variant (a stopped run keeps what it
    finished) and, with window sizes, ``window_size.png``. A variant whose config equals an earlier
    one's (the KPO window the model already uses) reuses that run."""
    chosen = {name: VARIANTS[name] for name in (variants or list(VARIANTS))}
    chosen |= {f"KPO window {w}": {"kpo_window": w} for w in window_sizes}
    summaries: dict[str, dict] = {}
    runs: list[tuple[dict, str]] = []  # (resolved model overrides, variant) of the runs so far
    out.mkdir(parents=True, exist_ok=True)
    for name, overrides in chosen.items():
        config = variant_config(base, overrides)
        resolved = asdict(model_config(config.model, config.model_overrides, config.architecture))
        same = next((earlier for settings, earlier in runs if settings == resolved and earlier in summaries), None)
        if same is not None:
            summaries[name] = summaries[same]
            continue
        run_dir = out / slug(name)
        train(config, run_dir, resume=True, body=body, progress=progress)
        model = model_from_checkpoint(run_dir / "checkpoint.pt", body)
        summaries[name] = {split_label(p): evaluate_detailed(model, SynthSplit(p)).summary for p in test_data}
        runs.append((resolved, name))
        write_tables(out, summaries, base)
    write_tables(out, summaries, base)
    if window_sizes:
        plot_window_sizes(out / "window_size.png", summaries, window_sizes)
    return summaries


def write_tables(out: Path, summaries: dict[str, dict], base: TrainConfig) -> None:
    steps = sum(s.steps for s in base.stages)
    lines = [
        f"Budget: {steps} steps x batch {base.batch_size} per variant; standard metrics.",
        "",
        "| variant | split | " + " | ".join(t for _, t in COLUMNS) + " |",
        "|" + "---|" * (len(COLUMNS) + 2),
    ]
    for name, by_split in summaries.items():
        for split, summary in by_split.items():
            lines.append(f"| {name} | {split} | " + " | ".join(f"{summary[k]:.2f}" for k, _ in COLUMNS) + " |")
    (out / "ablation.md").write_text("\n".join(lines) + "\n")
    (out / "ablation.json").write_text(json.dumps(summaries, indent=1))


def plot_window_sizes(path: Path, summaries: dict[str, dict], window_sizes: tuple[int, ...]) -> None:
    """J Err (PST) and Jitter against the KPO window, one line per test split (the paper's Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4), dpi=100)
    for split in next(iter(summaries.values())):
        for ax, key in zip(axes, ("j_err_pst", "jitter"), strict=True):
            ax.plot(window_sizes, [summaries[f"KPO window {w}"][split][key] for w in window_sizes], "o-", label=split)
    for ax, label in zip(axes, ("J Err (PST) mm", "Jitter (10^2 m/s^3)"), strict=True):
        ax.set_xscale("log", base=2)
        ax.set_xticks(window_sizes, [str(w) for w in window_sizes])
        ax.set_xlabel("KPO window (frames)")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
