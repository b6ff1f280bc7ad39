"""Training speed on this CPU: small windows/s per stage of its schedule and over the schedule, the
paper model's step time at batch 8 (fine-tuning, every loss), peak memory. Target: small >= 20 windows/s."""

from __future__ import annotations

import resource
import time

import torch

from livehps.body import BodyModel
from livehps.models import build_model
from livehps.train.config import Stage
from livehps.train.loop import model_config, set_trainable, step_losses, train_config
from livehps.train.losses import LossWeights

STAGES = {stage.name: stage for stage in train_config("small").stages}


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


def step_time(model, batch, stage: Stage, vertex_stride: int = 1, repeats: int = 3) -> float:
    parameters = set_trainable(model, stage.train)
    optimizer = torch.optim.AdamW(parameters, lr=1e-4)
    times = []
    for _ in range(repeats + 1):
        start = time.perf_counter()
        loss = sum(step_losses(model, batch, stage, LossWeights(), vertex_stride).values())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        times.append(time.perf_counter() - start)
    return sorted(times[1:])[len(times[1:]) // 2]


def main() -> None:
    body = BodyModel()
    batch = fake_batch(body, 8)
    for name in ("small", "paper"):
        model = build_model("livehps++", model_config(name), body=body)
        print(f"{name}: {sum(p.numel() for p in model.parameters()) / 1e6:.1f} M parameters (guidance included), "
              f"vertex loss on every {train_config(name).vertex_stride}. vertex")  # fmt: skip
        config = train_config(name)
        total_steps = total_seconds = 0.0
        for label, stage in STAGES.items():
            if name == "paper" and label != "finetune":
                continue
            seconds = step_time(model, batch, stage, config.vertex_stride, repeats=5 if name == "small" else 1)
            total_steps += stage.steps
            total_seconds += stage.steps * seconds
            print(f"  train step, batch 8, stage {label:9s}: {seconds:6.2f} s -> {8 / seconds:5.1f} windows/s")
        if name == "small":
            print(
                f"  over the small schedule's stages (step-weighted): {8 * total_steps / total_seconds:5.1f} windows/s"
            )
    print(f"peak memory (max RSS): {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
