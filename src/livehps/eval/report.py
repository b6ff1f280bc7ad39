"""Methods x splits -> the paper's Table 1 (Markdown, CSV, JSON), per-sequence breakdown,
bird's-eye-view trajectory plots per method (as the paper's Fig. 4) and error sweeps against
noise ratio and distance."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from livehps.eval.evaluate import PREDICTION_KEYS, SplitResult

COLUMNS = [("j_err_ps", "J Err (PS) mm"), ("v_err_ps", "V Err (PS) mm"), ("j_err_pst", "J Err (PST) mm"),
           ("v_err_pst", "V Err (PST) mm"), ("ang_err", "Ang Err deg"), ("accel_err", "Accel Err m/s^2"),
           ("jitter", "Jitter 10^2 m/s^3"), ("gt_jitter", "GT Jitter"), ("pa_mpjpe", "PA-MPJPE mm"),
           ("trans_err", "Transl. mm"), ("j_err_pst_unseen", "J Err (PST) no-point frames mm")]  # fmt: skip


def split_label(path: str | Path) -> str:
    """``/data/noisemotion/test.h5`` -> ``noisemotion/test``."""
    path = Path(path)
    return f"{path.parent.name}/{path.stem}"


def markdown_table(results: dict[str, dict[str, SplitResult]], note: str = "") -> str:
    """Table 1: one block of rows per split, one row per method."""
    header = "| split | method | " + " | ".join(title for _, title in COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(COLUMNS) + 2)]
    splits = sorted({s for by_split in results.values() for s in by_split})
    for split in splits:
        for method, by_split in results.items():
            if split in by_split:
                summary = by_split[split].summary
                values = " | ".join(f"{summary[key]:.2f}" for key, _ in COLUMNS)
                lines.append(f"| {split} | {method} | {values} |")
    shares = {split: by_split[split].summary.get("unseen_share", 0.0) for by_split in results.values()
              for split in by_split}  # fmt: skip
    scoring = (
        "Scored: frames with at least one human point (frames without one: "
        + ", ".join(f"{split} {100 * share:.1f} %" for split, share in sorted(shares.items()))
        + "; their J Err (PST) is the last column)"
    )
    note = f"{note} {scoring}." if note else f"{scoring}."
    return "\n".join(lines) + f"\n\n{note}\n"


def write_report(results: dict[str, dict[str, SplitResult]], out: Path, note: str = "") -> list[Path]:
    """table.md, table.csv, results.json (summaries and per-sequence rows), bev_<split>.png,
    error_vs_noise.png and error_vs_distance.png under ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from livehps.viz.capture import plot_bev

    out.mkdir(parents=True, exist_ok=True)
    written = [out / "table.md", out / "table.csv", out / "results.json"]
    written[0].write_text(markdown_table(results, note))
    with open(written[1], "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["split", "method", *(key for key, _ in COLUMNS), "frames"])
        for method, by_split in results.items():
            for split, result in by_split.items():
                writer.writerow([split, method, *(f"{result.summary[k]:.4f}" for k, _ in COLUMNS),
                                 result.summary["frames"]])  # fmt: skip
    written[2].write_text(json.dumps({method: {split: {"summary": r.summary, "sequences": r.sequences}
                                               for split, r in by_split.items()}
                                      for method, by_split in results.items()}, indent=1))  # fmt: skip
    splits = sorted({s for by_split in results.values() for s in by_split})
    for split in splits:
        shown = [m for m in results if split in results[m]]
        n_show = min(3, len(results[shown[0]][split].pelvis))
        fig, axes = plt.subplots(1, n_show, figsize=(4.5 * n_show, 4.5), dpi=100, squeeze=False)
        for k in range(n_show):
            trajectories = {"ground truth": results[shown[0]][split].pelvis[k][1]}
            trajectories |= {m: results[m][split].pelvis[k][0] for m in shown}
            plot_bev(axes[0, k], trajectories)
            axes[0, k].set_title(f"{split} sequence {k}")
        fig.tight_layout()
        path = out / f"bev_{split.replace('/', '_')}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    for key, label, bins in (("noise_ratio", "noise ratio", np.linspace(0, 0.8, 9)),
                             ("distance", "distance (m)", np.arange(5, 27.5, 2.5))):  # fmt: skip
        fig, ax = plt.subplots(figsize=(5.5, 4), dpi=100)
        for method, by_split in results.items():
            x = np.concatenate([v for r in by_split.values() for v in getattr(r, key)])
            y = np.concatenate([e for r in by_split.values() for e in r.frame_error_mm])
            which = np.digitize(x, bins)
            centres, means = [], []
            for b in range(1, len(bins)):
                if (which == b).sum() >= 5:
                    centres.append((bins[b - 1] + bins[b]) / 2)
                    means.append(y[which == b].mean())
            ax.plot(centres, means, "o-", label=method)
        ax.set_xlabel(label)
        ax.set_ylabel("J Err (PST) per frame, mm")
        ax.legend(fontsize=8)
        ax.set_title(f"error vs {label} (all splits)")
        fig.tight_layout()
        path = out / f"error_vs_{key.split('_')[0]}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written


def write_predictions(results: dict[str, dict[str, SplitResult]], out: Path) -> list[Path]:
    """Per method, split and sequence: ``out/<method>/<split label>/sequence_<k>.npz`` (a label is
    ``<folder>/<split>``, e.g. ``noisemotion/test``) with the arrays
    of ``eval.evaluate.PREDICTION_KEYS`` (documented in ``README.md`` beside them)."""
    written = []
    for method, by_split in results.items():
        for split, result in by_split.items():
            folder = out.joinpath(_safe_name(method), *(_safe_name(part) for part in split.split("/")))
            folder.mkdir(parents=True, exist_ok=True)
            for prediction in result.predictions:
                path = folder / f"sequence_{int(prediction['sequence']):03d}.npz"
                np.savez_compressed(path, **prediction)
                written.append(path)
    readme = out / "README.md"
    readme.write_text(
        "# Saved predictions (livehps eval --save-predictions)\n\n`<method>/<split>/sequence_<k>.npz`, "
        "one per evaluated sequence:\n\n" + "".join(f"- `{k}`: {v}\n" for k, v in PREDICTION_KEYS.items())
    )
    return [readme, *written]


def _safe_name(name: str) -> str:
    """A method or split label as a folder name (letters, digits, ``-_.+`` kept)."""
    return "".join(c if c.isalnum() or c in "-_.+" else "_" for c in name).strip("_") or "unnamed"
