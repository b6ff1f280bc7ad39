"""Training configs as data (``configs/train/*.yaml``): data, batch, the staged schedule."""

from __future__ import annotations

from dataclasses import dataclass, field

LOSS_GROUPS = ("guidance", "distill", "tbt", "nvp", "kpo", "smpl")


@dataclass
class Stage:
    """``steps`` optimiser steps of ``batch_size`` windows on the ``losses`` groups, updating only the
    ``train`` modules."""

    name: str
    steps: int
    losses: list[str]
    train: list[str]
    lr: float = 1e-3
    batch_size: int = 0  # windows a step; 0: the train config's ``batch_size``

    def __post_init__(self) -> None:
        for loss in self.losses:
            if loss not in LOSS_GROUPS:
                raise ValueError(f"stage {self.name}: unknown loss group {loss!r}; known: {LOSS_GROUPS}")
        if self.batch_size < 0:
            raise ValueError(
                f"stage {self.name}: batch_size {self.batch_size}; give a positive count, or 0 for the config's"
            )


def paper_stages(scale: float = 1.0) -> list[Stage]:
    """Guidance -> TBT (distilled) -> NVP + KPO -> solver -> end-to-end fine-tuning. ``translation``
    (a Table-2 translation estimator, absent in the full model) trains with the KPO losses."""

    def steps(n: int) -> int:
        return max(1, int(n * scale))

    return [
        Stage("guidance", steps(1000), ["guidance"], ["guidance"]),
        Stage("tbt", steps(1000), ["distill", "tbt"], ["tracker"]),
        Stage("nvp_kpo", steps(1000), ["nvp", "kpo"], ["velocity", "optimizer", "translation"]),
        Stage("solver", steps(1000), ["smpl"], ["rotation", "shape"]),
        Stage("finetune", steps(1000), ["distill", "tbt", "nvp", "kpo", "smpl"],
              ["tracker", "velocity", "optimizer", "translation", "rotation", "shape"], lr=2e-4),
    ]  # fmt: skip


@dataclass
class TrainConfig:
    model: str = "small"  # a model config name (configs/model) or YAML path
    model_overrides: dict = field(default_factory=dict)  # e.g. {optimizer: short} for the ablations
    architecture: str = "livehps++"
    train_data: list[str] = field(default_factory=list)  # <split>.h5 files
    val_data: list[str] = field(default_factory=list)  # windows of the model config's length (``window``)
    batch_size: int = 8
    stages: list[Stage] = field(default_factory=paper_stages)
    weight_decay: float = 1e-4
    warmup_steps: int = 50
    grad_clip: float = 1.0
    bf16: bool = False  # autocast matmuls to bfloat16 (CPU and GPU)
    joint_loss: str = "squared"  # beyond the paper: "euclidean" scores the joint terms by distance (losses.py)
    # beyond the paper: the KPO and solver joint terms also score acceleration, at this share of
    # their weight (losses.LossWeights.acceleration; 0: the paper)
    accel_loss: float = 0.0
    # beyond the paper: every training window also mirrored across the sensor's x = 0 plane
    # (train/data.mirror_window), twice the distinct windows; False: the paper (no augmentation)
    mirror_augment: bool = False
    vertex_stride: int = 1  # vertex loss on every k-th vertex (1 = all, the paper; >1 a cheaper CPU estimate)
    # frozen modules' outputs (the teacher's feature, the solver's inputs) computed once per stage
    # for every training window instead of at every step (train/loop.frozen_outputs)
    cache_frozen: bool = True
    checkpoint_every: int = 200
    keep_every: int = 0  # also keep a weights-only copy checkpoint-<step>.pt every N steps (0: none)
    validate_every: int = 200
    val_windows: int = 64
    seed: int = 0
    threads: int = 0  # torch threads, 0 = default
    # weights to start from (a checkpoint or shipped weights of the same architecture and model
    # config): continued training; modules the file lacks (a slim file's guidance) start fresh
    init: str = ""
    # how ``init`` widens a narrower tracker (models/widen.py): "copy" (Net2WiderNet: copied units,
    # which under Adam stay near their sources), "fresh" (new units at random, read by zero weights)
    # or "refresh" (fresh, and the tracker's units that duplicate another redrawn fresh)
    widen: str = "copy"
    # train on the points a human segmenter keeps (models/segmenter.py; "shipped" or a checkpoint
    # path; empty: every point, the paper): the inputs capture and eval give with --segment
    segmenter: str = ""

    def __post_init__(self) -> None:
        if self.widen not in ("copy", "fresh", "refresh"):
            raise ValueError(f"widen {self.widen!r}: use copy, fresh or refresh")
