"""``livehps ablate``: train and evaluate the Table 2 variants and the window-size study.

Every variant trains with the same train config (the budget) and only its ``model_overrides``
differ. A variant without a guidance network has no guidance stage and no distillation term; one
without NVP/KPO has no ``nvp_kpo`` stage: the steps of a dropped stage go to the fine-tuning
stage, so every variant gets the same number of optimiser steps (equal budget).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

from livehps.data.storage import SynthSplit
from livehps.eval.evaluate import evaluate_detailed
from livehps.eval.report import COLUMNS, split_label
from livehps.train.config import TrainConfig
from livehps.train.loop import model_from_checkpoint, train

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
    writes ``ablation.md``, ``ablation.json`` and, with window sizes, ``window_size.png``."""
    chosen = {name: VARIANTS[name] for name in (variants or list(VARIANTS))}
    chosen |= {f"KPO window {w}": {"kpo_window": w} for w in window_sizes}
    summaries: dict[str, dict] = {}
    for name, overrides in chosen.items():
        run_dir = out / slug(name)
        config = variant_config(base, overrides)
        train(config, run_dir, resume=True, body=body, progress=progress)
        model = model_from_checkpoint(run_dir / "checkpoint.pt", body)
        summaries[name] = {split_label(p): evaluate_detailed(model, SynthSplit(p)).summary for p in test_data}
    out.mkdir(parents=True, exist_ok=True)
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
    if window_sizes:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.6), dpi=100)
        for split in next(iter(summaries.values())):
            errors = [summaries[f"KPO window {w}"][split]["j_err_pst"] for w in window_sizes]
            ax.plot(window_sizes, errors, "o-", label=split)
        ax.set_xscale("log", base=2)
        ax.set_xlabel("KPO window (frames)")
        ax.set_ylabel("J Err (PST) mm")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "window_size.png")
        plt.close(fig)
    return summaries
