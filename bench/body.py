"""Body model forward time on this CPU at batch 64 and 2048 (targets: <= 150 ms, <= 5 s)."""

from __future__ import annotations

import time

import torch

from livehps.body import BodyModel


def time_forward(body: BodyModel, batch: int, repeats: int) -> float:
    """Median seconds of one no-grad forward pass with random poses and betas."""
    generator = torch.Generator().manual_seed(0)
    pose = 0.3 * torch.randn(batch, 24, 3, generator=generator)
    betas = torch.randn(batch, 10, generator=generator)
    transl = torch.randn(batch, 3, generator=generator)
    times = []
    with torch.no_grad():
        body(pose[:2], betas[:2], transl[:2])  # warm-up
        for _ in range(repeats):
            start = time.perf_counter()
            body(pose, betas, transl)
            times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2]


def main() -> None:
    body = BodyModel()
    print(f"body model: {body.n_vertices} vertices, threads={torch.get_num_threads()}")
    for batch, repeats, target in ((64, 20, 0.150), (2048, 3, 5.0)):
        seconds = time_forward(body, batch, repeats)
        verdict = "ok" if seconds <= target else "SLOW"
        print(f"forward B={batch:5d}: {seconds * 1000:8.1f} ms  (target <= {target * 1000:.0f} ms) {verdict}")


if __name__ == "__main__":
    main()
