"""The training loop (nanoGPT-style: one file, read top to bottom).

Staged schedule (``TrainConfig.stages``), AdamW with a cosine schedule and warm-up per stage,
gradient clipping, optional bf16 autocast, TensorBoard scalars, FLOP accounting (``train/flops.py``:
FLOPs per window, GFLOP/s and utilisation of the measured GEMM peak, in the progress bar,
TensorBoard ``perf/`` and ``summary.json``), validation, atomic checkpoints
with everything needed to continue exactly, and DistributedDataParallel under ``torchrun``.
Batches are a pure function of (seed, global step, rank): a resumed run sees the same data.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from livehps.body import BodyModel
from livehps.config import CONFIG_ROOT, load_config, named_yaml
from livehps.models import build_model
from livehps.models.checkpoint import (  # noqa: F401  (re-exported: the trainer's callers load through it)
    CheckpointError,
    code_version,
    float_weights,
    load_checkpoint,
    model_config,
    model_from_checkpoint,
    save_model,
    unwrap,
    write_atomic,
)
from livehps.models.config import ModelConfig
from livehps.models.segmenter import load_segmenter
from livehps.runtime import keep_freed_memory
from livehps.train.config import Stage, TrainConfig
from livehps.train.data import WindowDataset
from livehps.train.flops import Throughput, count_flops, peak_flops
from livehps.train.losses import LossWeights, guidance_loss, network_losses

# AdamW's fused kernel (one pass over all parameters; deterministic, the same state_dict): its step
# over the small model's 342,449 fine-tuned parameters 7.6 -> 1.2 ms here (the per-parameter loop
# that PyTorch picks on CPU), ~6 % of a tracker step. False: PyTorch's default implementation.
FUSED_ADAM = True


def train_config(name_or_path: str, overrides: dict | None = None) -> TrainConfig:
    return load_config(TrainConfig, named_yaml(CONFIG_ROOT / "train", name_or_path, "train config"), overrides)


def stage_at(stages: list[Stage], step: int) -> tuple[int, int]:
    """(stage index, step within the stage) of a global step."""
    for index, stage in enumerate(stages):
        if step < stage.steps:
            return index, step
        step -= stage.steps
    return len(stages), 0


def lr_at(stage: Stage, step: int, warmup: int) -> float:
    """Linear warm-up, then cosine decay to 10 % of the stage's learning rate."""
    warmup = min(warmup, max(stage.steps // 10, 1))
    if step < warmup:
        return stage.lr * (step + 1) / warmup
    progress = (step - warmup) / max(stage.steps - warmup, 1)
    return stage.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * progress)))


def check_stages(model: nn.Module, stages: list[Stage], architecture: str) -> None:
    """Every module a stage trains is declared by some model (``BodyModelHead.trainable``): a
    typo is an error; one that only other architectures have is skipped (schedules are shared),
    but a stage must train something of this one."""
    from livehps.models.registry import declared_modules

    known = declared_modules()
    for stage in stages:
        unknown = [name for name in stage.train if name not in known]
        if unknown:
            raise ValueError(f"stage {stage.name}: no model has a module {unknown[0]!r} (modules: {sorted(known)})")
        if stage.train and not set(stage.train) & set(model.trainable):
            raise ValueError(f"stage {stage.name}: trains {stage.train}, none of which {architecture} has "
                             f"(it has {list(model.trainable)})")  # fmt: skip


def set_trainable(model: nn.Module, modules: list[str]) -> list[nn.Parameter]:
    """Freeze every module not listed (eval mode, so BatchNorm statistics stay too); a declared
    module this variant lacks (None: an ablation without it) is skipped."""
    parameters = []
    for name in model.trainable:
        module = getattr(model, name)
        if module is None:
            continue
        trainable = name in modules
        module.train(trainable)
        for parameter in module.parameters():
            parameter.requires_grad_(trainable)
            if trainable:
                parameters.append(parameter)
    return parameters


def collate(dataset: WindowDataset, indices: list[int]) -> dict[str, torch.Tensor]:
    """The windows ``indices`` stacked, with their dataset ``index`` (B,)."""
    items = [dataset[i] for i in indices]
    return {key: torch.stack([item[key] for item in items]) for key in items[0]} | {"index": torch.tensor(indices)}


def stage_batch_size(config: TrainConfig, stage: Stage) -> int:
    """Windows a step of ``stage`` draws: its own ``batch_size``, else the train config's."""
    return stage.batch_size or config.batch_size


def sample_batch(dataset: WindowDataset, config: TrainConfig, step: int, rank: int,
                 batch_size: int | None = None) -> dict[str, torch.Tensor]:  # fmt: skip
    # a pure function of (seed, step, rank): resumed and distributed runs draw the same windows
    generator = torch.Generator().manual_seed((config.seed * 1_000_003 + step) * 1_009 + rank)
    count = batch_size or config.batch_size
    return collate(dataset, torch.randint(len(dataset), (count,), generator=generator).tolist())


def cacheable(model: nn.Module, stage: Stage) -> set[str]:
    """Outputs of frozen modules that ``stage`` reads and may take from a cache: ``teacher`` (the
    guidance network's feature for the distillation, when the guidance is frozen) and
    ``solver_inputs`` (everything before the SMPL solver, when the stage trains the solver alone)."""
    core = unwrap(model)
    kinds = set()
    if "distill" in stage.losses and getattr(core, "guidance", None) is not None and "guidance" not in stage.train:
        kinds.add("teacher")
    solver = getattr(core, "solver_modules", ())
    if solver and set(stage.losses) <= {"smpl"} and set(stage.train) <= set(solver):
        kinds.add("solver_inputs")
    return kinds


def cache_sources(model: nn.Module, kind: str) -> list[str]:
    """The modules whose outputs a ``cacheable`` kind holds: ``teacher`` the guidance network's,
    ``solver_inputs`` every module before the solver's."""
    core = unwrap(model)
    if kind == "teacher":
        return ["guidance"]
    return [name for name, _ in core.named_children() if name not in (*core.solver_modules, "guidance", "body")]


def sources_digest(model: nn.Module, kind: str) -> str:
    """A digest of the weights and buffers of ``cache_sources``: a kind cached by an earlier stage
    is still exact while it is unchanged (the guidance network, frozen after its own stage)."""
    core = unwrap(model)
    digest = hashlib.blake2b(digest_size=16)
    for name in cache_sources(core, kind):
        for tensor in getattr(core, name).state_dict().values():
            digest.update(tensor.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


@torch.no_grad()
def frozen_outputs(model: nn.Module, dataset: WindowDataset, kinds: set[str], chunk: int = 64) -> dict[str, dict]:
    """``kinds`` (``cacheable``) for every window of ``dataset``, in index order and fixed chunks, so a
    resumed run caches the same numbers: {kind: {key: (N, ...) tensor}}. The modules are frozen and
    in eval mode (``set_trainable``), so a window's outputs do not depend on its batch."""
    core = unwrap(model)
    parts: dict[str, list[dict[str, torch.Tensor]]] = {kind: [] for kind in kinds}
    for start in range(0, len(dataset), chunk):
        batch = collate(dataset, list(range(start, min(start + chunk, len(dataset)))))
        if "teacher" in kinds:
            guided = core.guide(batch["human_points"], batch["human_loc"], batch["translation"])
            parts["teacher"].append({"feature": guided["feature"]})
        if "solver_inputs" in kinds:
            parts["solver_inputs"].append(core.solver_inputs(batch["points"], batch["loc"]))
    return {kind: {key: torch.cat([part[key] for part in chunks]) for key in chunks[0]}
            for kind, chunks in parts.items()}  # fmt: skip


def gt_vertices(
    body: BodyModel, batch: dict[str, torch.Tensor], vertex_ids: torch.Tensor | None = None
) -> torch.Tensor:
    batch_size, length = batch["poses"].shape[:2]
    frames = batch_size * length
    with torch.no_grad():  # (B, S) betas: a window's frames share its shape
        out = body(batch["poses"].reshape(frames, 24, 3), batch["betas"], batch["smpl_trans"].reshape(frames, 3),
                   vertex_ids)  # fmt: skip
    return out.vertices.view(batch_size, length, -1, 3)


def extra_inputs(model: nn.Module, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Inputs beyond the points that a model takes (LIP: the simulated IMU readings)."""
    core = unwrap(model)
    return {"imu": batch["imu"]} if core.uses_imu else {}


def step_losses(
    model: nn.Module, batch: dict[str, torch.Tensor], stage: Stage, weights: LossWeights, vertex_stride: int = 1,
    cache: dict[str, dict[str, torch.Tensor]] | None = None,
) -> dict[str, torch.Tensor]:  # fmt: skip
    """All loss terms of one stage for one batch (the forward passes it needs, no more); the vertex
    loss uses every ``vertex_stride``-th vertex; ``cache``: ``frozen_outputs`` of the stage's
    dataset, read at the batch's ``index`` instead of running those modules."""
    cache = cache or {}
    core = unwrap(model)
    vertex_ids = None
    if vertex_stride > 1:
        vertex_ids = torch.arange(0, core.body.n_vertices, vertex_stride, device=batch["points"].device)
    terms = set(stage.losses)
    losses: dict[str, torch.Tensor] = {}
    if "guidance" in terms:
        losses.update(guidance_loss(core.guide(batch["human_points"], batch["human_loc"], batch["translation"]), batch))
    if terms - {"guidance"}:
        teacher = None
        if "teacher" in cache:
            teacher = cache["teacher"]["feature"][batch["index"]]
        elif "distill" in terms and core.guidance is not None:
            with torch.no_grad():
                teacher = core.guide(batch["human_points"], batch["human_loc"], batch["translation"])["feature"]
        inputs = extra_inputs(core, batch)
        if core.partial_forward:  # no module past the last one a loss reads
            inputs["until"] = "smpl" if "smpl" in terms else "kpo" if terms & {"nvp", "kpo"} else "tbt"
        if "solver_inputs" in cache:
            inputs["solver_inputs"] = {key: value[batch["index"]] for key, value in cache["solver_inputs"].items()}
        out = model(batch["points"], batch["loc"], vertex_ids, **inputs)
        vertices = gt_vertices(core.body, batch, vertex_ids) if "smpl" in terms else None
        losses.update(network_losses(out, batch, vertices, weights, terms, teacher))
    return losses


def save_checkpoint(path: Path, model: nn.Module, optimizer: torch.optim.Optimizer, step: int, config: TrainConfig,
                    model_cfg: ModelConfig, body: BodyModel) -> None:  # fmt: skip
    """Atomic (temp file + rename, digest beside it, the previous one kept); loadable with
    ``torch.load(weights_only=True)``."""
    core = unwrap(model)
    state = {
        "model": core.state_dict(), "optimizer": optimizer.state_dict(), "step": step,
        "rng": torch.get_rng_state(), "train_config": asdict(config), "model_config": asdict(model_cfg),
        "architecture": config.architecture, "body_digest": body.digest, "body_path": body.data_path,
        "code_version": code_version(), "world_size": int(os.environ.get("WORLD_SIZE", "1")),
    }  # fmt: skip
    write_atomic(path, state, keep_previous=True)  # the previous one is offered when this one turns out corrupt


class TrainingError(RuntimeError):
    """Training cannot go on (a non-finite loss or gradient); the last good checkpoint is kept."""


@torch.no_grad()
def validate(model: nn.Module, dataset: WindowDataset, config: TrainConfig) -> dict[str, float]:
    """The paper's metrics (standard definitions, ``eval/metrics.py``) on up to ``val_windows``
    windows, each window a sequence: ``j_err_ps`` ... ``jitter``; ``tbt_joint_error_mm`` and
    ``kpo_joint_error_mm`` (global joints of the tracker and of the KPO, before the solver); plus
    ``joint_error_mm`` (global SMPL joints) and ``joint_error_root_mm`` (root-aligned), the names
    earlier logs used."""
    from livehps.body import posed
    from livehps.eval.metrics import sequence_metrics, summarise
    from livehps.rotations import matrix_to_axis_angle

    core = unwrap(model)
    modes = {module: module.training for module in core.modules()}
    core.eval()

    def window_body(poses: torch.Tensor, betas: torch.Tensor, trans: torch.Tensor) -> dict:
        """One window's (L, 24, 3) poses on its one (10,) beta, (L, 3) trans -> ``posed`` arrays."""
        frame_betas = betas[None].expand(len(poses), -1).float().numpy()
        return posed(core.body, poses.numpy(), frame_betas, trans.float().numpy())

    metrics, module_errors = [], {"tbt_joint_error_mm": [], "kpo_joint_error_mm": []}
    for start in range(0, min(len(dataset), config.val_windows), config.batch_size):
        stop = min(start + config.batch_size, len(dataset), config.val_windows)
        items = [dataset[i] for i in range(start, stop)]
        batch = {key: torch.stack([item[key] for item in items]) for key in items[0]}
        out = core(batch["points"], batch["loc"], torch.empty(0, dtype=torch.long), **extra_inputs(core, batch))
        poses = matrix_to_axis_angle(out["rotmat"].float())
        seen = batch["has_human"]
        for key, joints in (("tbt_joint_error_mm", "joints_tbt"), ("kpo_joint_error_mm", "joints_kpo")):
            if joints in out:  # the modules before the solver: global joint error on frames with the person
                module_errors[key].append(1000 * (out[joints] - batch["joints"]).norm(dim=-1).mean(-1)[seen])
        for k in range(len(items)):
            pred = window_body(poses[k], out["betas"][k], out["smpl_trans"][k])
            gt = window_body(batch["poses"][k], batch["betas"][k], batch["smpl_trans"][k])
            metrics.append(sequence_metrics(pred, gt, float(batch["fps"][k]), seen=batch["has_human"][k].numpy()))
    for module, mode in modes.items():
        module.train(mode)
    summary = summarise(metrics)
    keys = ("j_err_ps", "v_err_ps", "j_err_pst", "v_err_pst", "ang_err", "accel_err", "jitter", "pa_mpjpe")
    modules = {key: float(torch.cat(values).mean()) for key, values in module_errors.items() if values}
    return (
        {key: summary[key] for key in keys}
        | modules
        | {
            "joint_error_mm": summary["j_err_pst"],
            "joint_error_root_mm": summary["j_err_ps"],
        }
    )


def start_from(model: nn.Module, path: str, body: BodyModel, architecture: str, model_cfg: ModelConfig,
               widen: str = "copy") -> list[str]:  # fmt: skip
    """Load ``path``'s weights into ``model`` for continued training; returns the modules that start
    fresh because the file lacks them (only the training-only guidance network may be absent). A
    file whose config differs only in wider tracker sizes (``models/widen.WIDENABLE``) is widened
    to the run's sizes first, computing what it computed (``widen``: "copy", Net2WiderNet, or
    "fresh" units); "refresh" widens as "fresh" and also redraws the tracker's units that duplicate
    another (``models/widen.refresh_duplicates``: earlier copies that training never parted)."""
    from livehps.config import from_dict, to_dict
    from livehps.models.registry import config_class
    from livehps.models.widen import WIDENABLE, refresh_duplicates, widened_state

    state = load_checkpoint(path, body)
    if state["architecture"] != architecture:
        raise CheckpointError(f"{path}: a {state['architecture']} checkpoint cannot start a {architecture} run")
    theirs_cfg = from_dict(config_class(architecture), state["model_config"], path)  # defaults for newer keys
    ours = {k: v for k, v in to_dict(model_cfg).items() if k != "use_guidance"}
    theirs = {k: v for k, v in to_dict(theirs_cfg).items() if k != "use_guidance"}
    differ = sorted(k for k in ours.keys() | theirs.keys() if ours.get(k) != theirs.get(k))
    weights = float_weights(state)
    if set(differ) & set(WIDENABLE) and set(differ) <= {*WIDENABLE, "name"}:  # a widened config has its own name
        try:
            weights = widened_state(weights, theirs_cfg, model_cfg, fresh=widen in ("fresh", "refresh"))
        except ValueError as error:
            raise CheckpointError(f"{path}: cannot widen its tracker to the run's sizes ({error})") from None
    elif differ:
        raise CheckpointError(f"{path}: model config differs from the run's in {differ}")
    if widen == "refresh":
        refresh_duplicates(weights, model_cfg)
    result = model.load_state_dict(weights, strict=False)
    missing = sorted({key.split(".")[0] for key in result.missing_keys})
    if result.unexpected_keys or set(missing) - {"guidance"}:
        raise CheckpointError(f"{path}: weights do not fit the run's model (missing {missing}, "
                              f"unexpected {result.unexpected_keys[:5]})")  # fmt: skip
    return missing


def train(config: TrainConfig, out: Path, resume: bool = False, body: BodyModel | None = None, progress: bool = True,
          stop_after: int | None = None) -> dict[str, float]:  # fmt: skip
    """Run (or continue) the schedule; returns the last losses and validation figures."""
    from torch.utils.tensorboard import SummaryWriter
    from tqdm import tqdm

    keep_freed_memory()  # no page faults on every step's activations (runtime.py)
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world_size > 1 and not torch.distributed.is_initialized():
        torch.distributed.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    if config.threads:
        torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    body = body or BodyModel()
    model_cfg = model_config(config.model, config.model_overrides, config.architecture)
    model = build_model(config.architecture, model_cfg, body=body)
    check_stages(model, config.stages, config.architecture)
    with_imu = model.uses_imu
    window = model_cfg.window  # the model's window is the one source of truth for the training windows
    segmenter = None
    if config.segmenter:
        segmenter = load_segmenter(None if config.segmenter == "shipped" else config.segmenter)
    dataset = WindowDataset(config.train_data, window, stride=max(1, window // 4), with_imu=with_imu,
                            segmenter=segmenter, mirror=config.mirror_augment)  # fmt: skip
    val_dataset = None
    if config.val_data:
        val_dataset = WindowDataset(config.val_data, window, with_imu=with_imu, segmenter=segmenter)
    checkpoint = out / "checkpoint.pt"
    step, optimizer_state = 0, None
    if resume and checkpoint.exists():
        state = load_checkpoint(checkpoint, body)
        model.load_state_dict(state["model"])
        step, optimizer_state = int(state["step"]), state["optimizer"]
        if step and stage_at(config.stages, step - 1)[0] != stage_at(config.stages, step)[0]:
            optimizer_state = None  # saved at a stage boundary: the next stage starts a fresh optimiser anyway
        torch.set_rng_state(state["rng"])
    if config.init and step == 0:
        start_from(model, config.init, body, config.architecture, model_cfg, config.widen)
    wrapped = model
    if world_size > 1:
        wrapped = nn.parallel.DistributedDataParallel(model, find_unused_parameters=True)
    writer = SummaryWriter(out / "tensorboard") if rank == 0 else None
    weights = LossWeights(joint_error=config.joint_loss, acceleration=config.accel_loss)
    throughput = Throughput(peak_flops(torch.bfloat16 if config.bf16 else torch.float32))
    total = sum(stage.steps for stage in config.stages)
    last: dict[str, float] = {}
    bar = tqdm(total=total, initial=step, desc="train", disable=not progress or rank != 0)
    current_stage, optimizer, cache = -1, None, {}
    stage_caches: dict[str, tuple[str, dict]] = {}  # kind -> (sources_digest, frozen_outputs), across stages
    while step < total:
        index, local_step = stage_at(config.stages, step)
        stage = config.stages[index]
        if index != current_stage:  # a new optimiser per stage, over that stage's modules
            parameters = set_trainable(model, stage.train)
            optimizer = torch.optim.AdamW(parameters, lr=stage.lr, weight_decay=config.weight_decay,
                                          fused=FUSED_ADAM)  # fmt: skip
            cache, started = {}, time.perf_counter()
            # a stage that trains a cache's sources stales it for good: its memory is freed
            stage_caches = {kind: kept for kind, kept in stage_caches.items()
                            if not set(stage.train) & set(cache_sources(wrapped, kind))}  # fmt: skip
            if config.cache_frozen and stage.steps * stage_batch_size(config, stage) >= len(dataset):  # pays
                for kind in cacheable(wrapped, stage):  # an earlier stage's cache while its sources are unchanged
                    digest = sources_digest(wrapped, kind)
                    if kind not in stage_caches or stage_caches[kind][0] != digest:
                        stage_caches[kind] = digest, frozen_outputs(wrapped, dataset, {kind})[kind]
                    cache[kind] = stage_caches[kind][1]
            throughput.record(stage.name, 0, time.perf_counter() - started)  # the stage's speed counts the caching
            if optimizer_state is not None:
                optimizer.load_state_dict(optimizer_state)
                optimizer_state = None
            current_stage = index
        for group in optimizer.param_groups:
            group["lr"] = lr_at(stage, local_step, config.warmup_steps)
        started = time.perf_counter()
        batch_size = stage_batch_size(config, stage)
        batch = sample_batch(dataset, config, step, rank, batch_size)

        def forward_backward(batch=batch, stage=stage, optimizer=optimizer, cache=cache) -> tuple[dict, torch.Tensor]:
            device = "cuda" if torch.cuda.is_available() else "cpu"
            with torch.autocast(device, dtype=torch.bfloat16, enabled=config.bf16):
                losses = step_losses(wrapped, batch, stage, weights, config.vertex_stride, cache)
            loss = sum(losses.values())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            return losses, loss

        if stage.name not in throughput.flops_per_window:  # counted once per stage, on the step itself
            (losses, loss), flops = count_flops(forward_backward)
            throughput.flops_per_window[stage.name] = flops / batch_size
        else:
            losses, loss = forward_backward()
        norm = torch.nn.utils.clip_grad_norm_(
            [p for g in optimizer.param_groups for p in g["params"]], config.grad_clip
        )
        if not (torch.isfinite(loss) and torch.isfinite(norm)):  # stop before the weights are touched
            terms = ", ".join(f"{name}={float(value.detach()):.4g}" for name, value in losses.items())
            kept = f"the last good checkpoint {checkpoint} is kept" if checkpoint.exists() else "no checkpoint yet"
            raise TrainingError(f"step {step + 1} ({stage.name}): non-finite loss or gradient ({terms}); {kept}")
        optimizer.step()
        step += 1
        speed = throughput.record(stage.name, batch_size * world_size, time.perf_counter() - started)
        last = {name: float(value.detach()) for name, value in losses.items()} | {"loss": float(loss.detach())}
        if writer is not None:
            for name, value in last.items():
                writer.add_scalar(f"{stage.name}/{name}", value, step)
            for name, value in speed.items():
                writer.add_scalar(f"perf/{name}", value, step)
        bar.update()
        bar.set_postfix(stage=stage.name, loss=f"{last['loss']:.4f}", GFLOPs=f"{speed['gflops']:.1f}",
                        util=f"{100 * speed['utilisation']:.1f}%")  # fmt: skip
        if rank == 0 and (step % config.checkpoint_every == 0 or step in (total, stop_after)):
            save_checkpoint(checkpoint, wrapped, optimizer, step, config, model_cfg, body)
        if rank == 0 and config.keep_every and step % config.keep_every == 0:
            save_model(out / f"checkpoint-{step}.pt", wrapped, config.architecture, body, {"step": step})
        if val_dataset is not None and rank == 0 and (step % config.validate_every == 0 or step == total):
            figures = validate(model, val_dataset, config)
            last.update(figures)
            if writer is not None:
                for name, value in figures.items():
                    writer.add_scalar(f"val/{name}", value, step)
        if stop_after is not None and step >= stop_after:
            break
    bar.close()
    if writer is not None:
        writer.close()
    if rank == 0:  # this process's figures (a resumed run: the steps since the resume)
        summary = {"throughput": throughput.summary(), "last": last, "step": step}
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return last
