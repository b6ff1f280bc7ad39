"""Inference latency per 32-frame window at batch 1 (targets: small <= 30 ms; paper fp32 <= 300 ms,
bf16 weights <= 120 ms), the baselines' latencies, and peak memory."""

from __future__ import annotations

import resource
import time

import torch

from livehps.body import BodyModel
from livehps.models import build_model
from livehps.train.loop import model_config


def latency(model, repeats: int) -> float:
    points, loc = 0.3 * torch.randn(1, 32, 256, 3), torch.randn(1, 32, 3)
    model.infer(points, loc)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        model.infer(points, loc)
        times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2] * 1000


def main() -> None:
    body = BodyModel()
    torch.manual_seed(0)
    for name, target in (("small", 30), ("paper", 300)):
        model = build_model("livehps++", model_config(name), body=body).eval()
        fp32 = latency(model, 20 if name == "small" else 5)
        print(f"{name:5s} fp32: {fp32:7.1f} ms per 32-frame window (target <= {target})")
        if name == "paper":
            bf16 = latency(model.cast_weights(torch.bfloat16), 5)
            print(f"paper bf16 weights: {bf16:7.1f} ms per window (target <= 120)")
    for architecture in ("livehps", "lidarcap"):
        for name in ("small", "paper"):
            model = build_model(
                architecture, model_config(f"{architecture}-{name}", None, architecture), body=body
            ).eval()
            ms = latency(model, 20 if name == "small" else 3)
            print(f"{architecture} {name}: {ms:7.1f} ms per 32-frame window (fp32)")
    print(f"peak memory (max RSS): {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
