"""The body gate's study (docs/model.md "The body gate"): the shipped network behind the shipped
segmenter, behind an oracle segmenter (the simulator's labels of the same 256 sampled points as
the probability) and behind the segmenter gated by the network's body (``BodyGate``) at each
setting given, on validation splits. Capture's other defaults (mirror averaging, no refinement).

    .venv/bin/python scripts/gate_study.py --data runs/d4/val64/val.h5,runs/d4/noisemotion/val.h5 \
        --variants none,oracle,0.18:0.9:1,0.18:0.9:2

A variant ``R:S:N`` gates at radius R m, keeps points the segmenter gives at least S, N passes.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import livehps.eval.evaluate as evaluate
from livehps.capture import load_model
from livehps.lidar.raycast import HUMAN
from livehps.models.segmenter import BodyGate, keep_human
from livehps.preprocess import sample_indices
from livehps.synth.storage import SynthSplit


def oracle_probability(split: SynthSplit, sequence: int, points: np.ndarray) -> np.ndarray:
    """(T, P) 1 where the sampled point is a human hit, from the split's raw crops and labels
    (each frame's sample rebuilt as synthesis builds it, checked against the stored points)."""
    h5 = split.h5
    first, last = split.seq_offsets[sequence], split.seq_offsets[sequence + 1]
    offsets = h5["raw_offsets"][first : last + 1]
    raw_points = h5["raw_points"][offsets[0] : offsets[-1]].astype(np.float64)
    raw_labels = h5["raw_labels"][offsets[0] : offsets[-1]]
    probability = np.zeros(points.shape[:2])
    for frame in range(last - first):
        rows = slice(offsets[frame] - offsets[0], offsets[frame + 1] - offsets[0])
        if rows.stop > rows.start:
            indices = sample_indices(raw_points[rows], points.shape[1])
            sampled = raw_points[rows][indices]
            if np.abs(sampled - sampled.mean(0) - points[frame]).max() > 1e-3:
                raise ValueError(f"{split.path}: sequence {sequence} frame {frame}: the sample is not the stored one")
            probability[frame] = raw_labels[rows][indices] == HUMAN
    return probability


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="validation splits, comma-separated .h5")
    parser.add_argument("--variants", default="none,oracle,0.18:0.9:2")
    args = parser.parse_args()
    torch.set_num_threads(2)
    model = load_model(refine=False)
    current: dict = {}
    predict = evaluate.predict_sequence
    segment_inputs = evaluate.segment_inputs

    def remember(model_, split, sequence):  # the oracle needs to know which sequence it segments
        current.update(split=split, sequence=sequence)
        return predict(model_, split, sequence)

    def oracle(model_, points, loc, valid):
        probability = oracle_probability(current["split"], current["sequence"], points)
        return keep_human(points, loc, valid, probability)[:3]

    evaluate.predict_sequence = remember
    for variant in args.variants.split(","):
        evaluate.segment_inputs = oracle if variant == "oracle" else segment_inputs
        model.gate = None
        if variant not in ("none", "oracle"):
            radius, sure, passes = variant.split(":")
            model.gate = BodyGate(float(radius), float(sure), int(passes))
        for path in args.data.split(","):
            summary = evaluate.evaluate_detailed(model, SynthSplit(path)).summary
            print(f"{variant:>14} {path}: J Err (PS) {summary['j_err_ps']:.1f} mm, PST {summary['j_err_pst']:.1f} mm, "
                  f"Ang Err {summary['ang_err']:.1f} deg, Jitter {summary['jitter']:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
