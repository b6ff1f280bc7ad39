"""Test-time refinement variants on validation splits: J Err (PS) / PST (mm), Ang Err (deg) and
Jitter (10^2 m/s^3) of the shipped model with capture's defaults (mirrored, behind the segmenter),
without refinement, with ``Refinement()`` and with each variant given as ``field=value,...``
(fields of ``models/refine.Refinement``), and the seconds each took. What chose the refinement's
settings (docs/model.md "Test-time refinement").

    .venv/bin/python bench/refine.py --data runs/d4/val64/val.h5,runs/d4/noisemotion/val.h5 prior=1.0 prior=10
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import yaml

from livehps.body import BodyModel
from livehps.capture import load_model
from livehps.config import from_dict
from livehps.eval.evaluate import evaluate_detailed
from livehps.models.refine import Refinement
from livehps.synth.storage import SynthSplit

COLUMNS = ("j_err_ps", "j_err_pst", "ang_err", "jitter")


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
    parser.add_argument("variants", nargs="*", help="field=value,... of Refinement")
    args = parser.parse_args()
    rows: dict[str, Refinement | None] = {} if args.only else {"none": None, "Refinement()": Refinement()}
    rows |= {spec: variant(spec) for spec in args.variants}
    model = load_model(args.checkpoint, BodyModel())
    paths = [Path(path) for path in args.data.split(",") if path]
    for name, refinement in rows.items():
        model.refinement = refinement
        started = time.perf_counter()
        cells = []
        for path in paths:
            summary = evaluate_detailed(model, SynthSplit(path)).summary
            cells.append(f"{path.parent.name}/{path.stem} " + " / ".join(f"{summary[key]:.2f}" for key in COLUMNS))
        print(f"{name:32s} " + " | ".join(cells) + f"  ({time.perf_counter() - started:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
