"""Training speed on this CPU: small windows/s per stage of its schedule and over the schedule, the
paper model's step time at batch 8 (fine-tuning, every loss), FLOPs per window (PyTorch's counter,
``train/flops.py``), achieved GFLOP/s and utilisation of the measured fp32 GEMM peak, peak memory."""

from __future__ import annotations

import resource
import time

import torch

from livehps.body import BodyModel
from livehps.models import build_model
from livehps.train.config import Stage
from livehps.train.flops import count_flops, peak_flops
from livehps.train.loop import model_config, set_trainable, step_losses, train_config
from livehps.train.losses import LossWeights

STAGES = {stage.name: stage for stage in train_config("small").stages}
BATCH = 8


def fake_batch(body: BodyModel, batch: int, length: int = 32) -> dict[str, torch.Tensor]:
    generator = torch.Generator().manual_seed(0)
    poses = 0.2 * torch.randn(batch, length, 24, 3, generator=generator)
    joints = torch.randn(batch, length, 24, 3, generator=generator)
    return {
        "points": 0.3 * torch.randn(batch, length, 256, 3, generator=generator),
        "loc": torch.randn(batch, length, 3),
        "human_points": 0.3 * torch.randn(batch, length, 256, 3),
        "human_loc": torch.randn(batch, length, 3),
        "joints": joints,
        "translation": joints[:, :, 0],
        "poses": poses,
        "rot6d": torch.randn(batch, length, 24, 6),
        "betas": torch.randn(batch, 10),
        "smpl_trans": torch.randn(batch, length, 3),
        "has_human": torch.ones(batch, length, dtype=torch.bool),
    }


def step_time(model, batch, stage: Stage, vertex_stride: int = 1, repeats: int = 3) -> tuple[float, int]:
    """(median seconds of a training step, FLOPs of one step's forward and backward)."""
    parameters = set_trainable(model, stage.train)
    optimizer = torch.optim.AdamW(parameters, lr=1e-4)

    def forward_backward() -> None:
        loss = sum(step_losses(model, batch, stage, LossWeights(), vertex_stride).values())
        optimizer.zero_grad()
        loss.backward()

    _, flops = count_flops(forward_backward)
    times = []
    for _ in range(repeats + 1):
        start = time.perf_counter()
        forward_backward()
        optimizer.step()
        times.append(time.perf_counter() - start)
    return sorted(times[1:])[len(times[1:]) // 2], flops


def main() -> None:
    body = BodyModel()
    batch = fake_batch(body, BATCH)
    peak = peak_flops(torch.float32)
    print(f"fp32 GEMM peak (measured, {torch.get_num_threads()} threads): {peak / 1e9:.0f} GFLOP/s; "
          f"bf16: {peak_flops(torch.bfloat16) / 1e9:.0f} GFLOP/s")  # fmt: skip
    for name in ("small", "paper"):
        model = build_model("livehps++", model_config(name), body=body)
        print(f"{name}: {sum(p.numel() for p in model.parameters()) / 1e6:.1f} M parameters (guidance included), "
              f"vertex loss on every {train_config(name).vertex_stride}. vertex")  # fmt: skip
        config = train_config(name)
        total_steps = total_seconds = total_flops = 0.0
        for label, stage in STAGES.items():
            if name == "paper" and label != "finetune":
                continue
            seconds, flops = step_time(model, batch, stage, config.vertex_stride, repeats=5 if name == "small" else 1)
            total_steps += stage.steps
            total_seconds += stage.steps * seconds
            total_flops += stage.steps * flops
            print(f"  train step, batch {BATCH}, stage {label:9s}: {seconds:6.2f} s -> {BATCH / seconds:5.1f} w/s, "
                  f"{flops / BATCH / 1e9:6.2f} GFLOP/window, {flops / seconds / 1e9:6.1f} GFLOP/s, "
                  f"utilisation {100 * flops / seconds / peak:4.1f} %")  # fmt: skip
        if name == "small":
            print(f"  over the small schedule's stages (step-weighted): {BATCH * total_steps / total_seconds:5.1f} "
                  f"windows/s, utilisation {100 * total_flops / total_seconds / peak:4.1f} %")  # fmt: skip
    print(f"peak memory (max RSS): {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
