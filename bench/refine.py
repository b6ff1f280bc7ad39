"""Test-time refinement variants on validation splits: J Err (PS) / PST (mm), Ang Err (deg) and
Jitter (10^2 m/s^3) of the shipped model with capture's defaults (mirrored, behind the segmenter),
without refinement, with ``Refinement()`` and with each variant given as ``field=value,...``
(fields of ``models/refine.Refinement``), and the seconds each took. What chose the refinement's
settings (docs/model.md "Test-time refinement").

``--continuity 0,3,6,9``: instead, how far rounding moves the answer. Those sequences of the first
split are captured from their raw points (capture's defaults; ``--no-segment``: without the
segmenter) and again with the points rounded to a 5 um grid (what a text export does); printed
per sequence: the largest change of any joint (mm) and the frames where some joint moved by more
than 1 mm.

    .venv/bin/python bench/refine.py --data runs/d4/val64/val.h5,runs/d4/noisemotion/val.h5 prior=1.0 prior=10
    .venv/bin/python bench/refine.py --data runs/d4/noisemotion/val.h5 --continuity 0,3,6,9 --no-segment eps=1.0e-8
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import yaml

from livehps.body import BodyModel
from livehps.capture import PointSequence, load_model
from livehps.capture.pipeline import capture_sequence
from livehps.config import from_dict
from livehps.eval.evaluate import evaluate_detailed
from livehps.models.refine import Refinement
from livehps.synth.storage import SynthSplit

COLUMNS = ("j_err_ps", "j_err_pst", "ang_err", "jitter")
ROUNDING = 5e-6  # m: the grid of a text export at 1e-6 m's precision, 5x coarser


def raw_and_rounded(split: SynthSplit, sequence: int) -> tuple[PointSequence, PointSequence]:
    """One synthesised sequence's raw cropped points as a capture input, and the same rounded to
    ``ROUNDING``."""
    frames = [
        np.asarray(split.raw_frame(sequence, t)[0], dtype=np.float64) for t in range(split.sequence_length(sequence))
    ]
    fps = float(split.seq_fps[sequence])
    times, sources = np.arange(len(frames)) / fps, [f"sequence {sequence} frame {t}" for t in range(len(frames))]
    rounded = [np.round(frame / ROUNDING) * ROUNDING for frame in frames]
    return PointSequence(frames, times, sources, fps), PointSequence(rounded, times, sources, fps)


def continuity(model, pairs: list[tuple[PointSequence, PointSequence]]) -> str:
    """Per (raw, rounded) pair (``raw_and_rounded``): the largest joint change (mm) between their
    captures, and the frames with a joint moved by more than 1 mm."""
    cells = []
    for raw, rounded in pairs:
        change = capture_sequence(model, raw).joints - capture_sequence(model, rounded).joints
        change = 1000 * np.linalg.norm(change, axis=-1).max(axis=-1)
        cells.append(f"{change.max():.3f} mm, {int((change > 1).sum())} frames")
    return " | ".join(cells)


def variant(spec: str) -> Refinement:
    """``"prior=3.0,iterations=48"`` -> ``Refinement`` with those fields changed (values read as
    YAML scalars; an unknown field is named by ``config.from_dict``)."""
    items = (item.partition("=") for item in spec.split(","))
    return from_dict(Refinement, {name: yaml.safe_load(value) for name, _, value in items}, spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="validation splits, comma-separated <split>.h5")
    parser.add_argument("--checkpoint", default=None, help="weights (default: the shipped model)")
    parser.add_argument("--only", action="store_true", help="only the variants (no baseline rows)")
    parser.add_argument("--continuity", default="", help="sequences of the first split: rounding's effect instead")
    parser.add_argument("--no-segment", action="store_true", help="without the shipped segmenter")
    parser.add_argument("variants", nargs="*", help="field=value,... of Refinement")
    args = parser.parse_args()
    rows: dict[str, Refinement | None] = {} if args.only else {"none": None, "Refinement()": Refinement()}
    rows |= {spec: variant(spec) for spec in args.variants}
    model = load_model(args.checkpoint, BodyModel(), segment=not args.no_segment)
    paths = [Path(path) for path in args.data.split(",") if path]
    sequences = [int(index) for index in args.continuity.split(",") if index]
    pairs = [raw_and_rounded(SynthSplit(paths[0]), sequence) for sequence in sequences]  # read once
    for name, refinement in rows.items():
        model.refinement = refinement
        started = time.perf_counter()
        if pairs:
            line = continuity(model, pairs)
        else:
            cells = []
            for path in paths:
                summary = evaluate_detailed(model, SynthSplit(path)).summary
                cells.append(f"{path.parent.name}/{path.stem} " + " / ".join(f"{summary[key]:.2f}" for key in COLUMNS))
            line = " | ".join(cells)
        print(f"{name:32s} {line}  ({time.perf_counter() - started:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
