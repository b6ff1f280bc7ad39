"""Experiment (issue 14): does the torso frame let the SMPL solver keep the heading the joints hold?

Both variants start from the same trained network (default: the checkpoint given, world frame),
get a fresh solver (same seed) and train only the solver stage for the same steps on the same
batches; then `eval/diagnose.py` reports where the heading is lost on the validation split.
Usage: python bench/solver_frame.py CHECKPOINT TRAIN.h5[,TRAIN.h5] VAL.h5 [STEPS] [BATCH] [input,torso]
"""

from __future__ import annotations

import dataclasses
import sys
import time

import torch

from livehps.body import BodyModel
from livehps.eval.diagnose import heading_report
from livehps.models import build_model
from livehps.synth.storage import SynthSplit
from livehps.train.config import Stage, TrainConfig
from livehps.train.data import WindowDataset
from livehps.train.loop import load_checkpoint, lr_at, model_config, sample_batch, set_trainable, step_losses
from livehps.train.losses import LossWeights


def train_solver(state: dict, body: BodyModel, dataset: WindowDataset, solver_frame: str, steps: int,
                 batch_size: int) -> torch.nn.Module:  # fmt: skip
    config = dataclasses.replace(model_config("small"), **{k: v for k, v in state["model_config"].items()
                                                           if k in ("frame", "normalisation")})  # fmt: skip
    config = dataclasses.replace(config, frame=state["model_config"].get("frame", "world"), solver_frame=solver_frame,
                                 use_guidance=False)  # fmt: skip
    torch.manual_seed(0)
    model = build_model("livehps++", config, body=body)
    trained = {k: v for k, v in state["model"].items() if not k.startswith(("rotation.", "shape."))}
    missing = model.load_state_dict(trained, strict=False).missing_keys
    assert all(k.startswith(("rotation.", "shape.")) for k in missing), missing
    stage = Stage("solver", steps, ["smpl"], ["rotation", "shape"])
    parameters = set_trainable(model, stage.train)
    optimizer = torch.optim.AdamW(parameters, lr=1e-3, weight_decay=1e-4)
    train_config = TrainConfig(batch_size=batch_size)
    for step in range(steps):
        for group in optimizer.param_groups:
            group["lr"] = lr_at(stage, step, 50)
        loss = sum(step_losses(model, sample_batch(dataset, train_config, step, 0), stage, LossWeights(), 8).values())
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return model.eval()


def main() -> None:
    checkpoint, train, val = sys.argv[1:4]
    steps = int(sys.argv[4]) if len(sys.argv) > 4 else 300
    batch_size = int(sys.argv[5]) if len(sys.argv) > 5 else 8
    torch.set_num_threads(1)
    body = BodyModel()
    state = load_checkpoint(checkpoint, body)
    dataset = WindowDataset(train.split(","), 32, stride=8, with_imu=False)
    print(f"{checkpoint}: frame={state['model_config'].get('frame', 'world')}, solver-only training, "
          f"{steps} steps x batch {batch_size}, same seed and batches")  # fmt: skip
    for solver_frame in (sys.argv[6] if len(sys.argv) > 6 else "input,torso").split(","):
        started = time.perf_counter()
        model = train_solver(state, body, dataset, solver_frame, steps, batch_size)
        report = heading_report(model, SynthSplit(val))
        print(
            f"  solver_frame={solver_frame:5s} ({time.perf_counter() - started:.0f} s): "
            + ", ".join(f"{k}={v:.3g}" for k, v in report.items()),
            flush=True,
        )


if __name__ == "__main__":
    main()
