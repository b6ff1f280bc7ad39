"""The KPO's candidate scoring, fused (``_CandidateAttention``, one window at a time) against
autograd over the formula (``PoseOptimizer.fused = False``), alternated in one process (this
machine's speed swings between runs; a ratio measured side by side does not): forward and
backward in training, forward without gradient, at the training batch (16 windows of 32 frames)
and at capture's sizes (1-4 windows). Without a gradient both rows run the formula (the KPO takes
the fused path only where a gradient is taken): their ratio is this machine's noise.

    .venv/bin/python bench/kpo.py [--repeats 12] [--model small-wide]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from livehps.body import BodyModel
from livehps.models import build_model
from livehps.models.livehps_pp import PoseOptimizer
from livehps.runtime import keep_freed_memory
from livehps.train.loop import model_config


def kpo_seconds(optimizer: PoseOptimizer, inputs: list[torch.Tensor], upstream: torch.Tensor, train: bool) -> float:
    """Seconds of one KPO forward (and backward, with ``train``) on ``inputs``."""
    started = time.perf_counter()
    if train:
        leaves = [tensor.clone().requires_grad_() for tensor in inputs]
        (optimizer(*leaves) * upstream).sum().backward()
    else:
        with torch.no_grad():
            optimizer(*inputs)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=12)
    parser.add_argument("--model", default="small-wide")
    args = parser.parse_args()
    keep_freed_memory()
    torch.manual_seed(0)
    config = model_config(args.model)
    optimizer = build_model("livehps++", config, body=BodyModel()).optimizer
    print(f"{args.model} KPO, {torch.get_num_threads()} threads, medians of {args.repeats} alternated runs")
    for windows, train in ((16, True), (16, False), (4, False), (1, False)):
        shape = (windows, config.window)
        positions, velocities = torch.randn(*shape, 25, 3), 0.05 * torch.randn(*shape, 25, 3)
        inputs = [positions, velocities, torch.randn(*shape, config.feature_dim), torch.randn(*shape, 3)]
        upstream = torch.randn(*shape, 25, 3)
        seconds = {True: [], False: []}
        for _ in range(args.repeats):
            for fused in (True, False):
                PoseOptimizer.fused = fused
                seconds[fused].append(kpo_seconds(optimizer, inputs, upstream, train))
        PoseOptimizer.fused = True
        fused, unfused = statistics.median(seconds[True]), statistics.median(seconds[False])
        label = "forward + backward" if train else "forward, no gradient"
        print(f"  {windows:2d} windows x {config.window} frames, {label:20s}: fused {1000 * fused:7.2f} ms, "
              f"formula {1000 * unfused:7.2f} ms, ratio {unfused / fused:4.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
