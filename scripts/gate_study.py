"""The body gate's study (docs/model.md "The body gate"): the shipped network behind the shipped
segmenter, behind an oracle segmenter (the simulator's labels of the same 256 sampled points as
the probability, from ``train.segmenter.labelled_frames``) and behind the segmenter gated by the
network's body (``BodyGate``) at each setting given, on validation splits. Capture's other
defaults (mirror averaging, no refinement).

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
from livehps.models.segmenter import BodyGate, keep_human
from livehps.synth.storage import SynthSplit
from livehps.train.segmenter import labelled_frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="validation splits, comma-separated .h5")
    parser.add_argument("--variants", default="none,oracle,0.18:0.9:2")
    args = parser.parse_args()
    torch.set_num_threads(2)
    model = load_model(refine=False)
    current: dict = {}
    labels: dict = {}  # split path -> its frames' labels (train.segmenter.labelled_frames), once each
    predict = evaluate.predict_sequence
    segment_inputs = evaluate.segment_inputs

    def remember(model_, split, sequence):  # the oracle needs to know which sequence it segments
        current.update(split=split, sequence=sequence)
        return predict(model_, split, sequence)

    def oracle(model_, points, loc, valid):
        split, sequence = current["split"], current["sequence"]
        data = labels.setdefault(str(split.path), labelled_frames([str(split.path)]))
        frames = slice(split.seq_offsets[sequence], split.seq_offsets[sequence + 1])
        if not np.allclose(data.points[frames], points, atol=1e-4):
            raise ValueError(f"{split.path}: sequence {sequence}: the labelled samples are not the stored points")
        return keep_human(points, loc, valid, data.human[frames].astype(np.float64))[:3]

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
