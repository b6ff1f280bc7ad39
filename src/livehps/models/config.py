"""Model configs as data (``configs/model/*.yaml``): sizes and the ablation switches of Table 2."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ModelConfig:
    """LiveHPS++ sizes and switches.

    normalisation: ``trajectory`` (TBT: frame-wise mean subtraction + the trajectory branch),
    ``frame`` (frame-wise only), ``sequence`` (subtract the first frame's mean from every frame).
    optimizer: ``kpo`` (candidates from every frame within ``kpo_window``), ``short`` (from the
    previous frame only), ``long`` (from the first frame only), ``none`` (no NVP and no KPO).
    """

    name: str = "small"
    window: int = 32  # L, frames per window
    n_points: int = 256
    feature_dim: int = 128  # F (1024 in the paper)
    point_dims: tuple[int, ...] = (32, 64)  # per-point MLP before the max-pooled layer
    global_dim: int = 0  # the PointNet's max-pooled frame feature (0: feature_dim, the paper's 1024 = F)
    input_transforms: bool = False  # PointNet's 3x3 and 64x64 T-Nets (LiveHPS's tracker has them)
    trajectory_dim: int = 64
    tracker_hidden: int = 0  # GRU units per direction (0: feature_dim / 2, the paper's 512 of 1024)
    decoder_dims: tuple[int, ...] = ()  # the joints decoder's hidden widths (empty: F/2, F/4, the paper's)
    attention_dim: int = 64  # NVP and KPO token width
    attention_heads: int = 4
    temporal_dim: int = 128  # SMPL solver temporal transformer width (1024 in LiveHPS)
    temporal_ff: int = 256
    joint_embed: int = 32  # per-joint share of the temporal output (256 in LiveHPS)
    spatial_dim: int = 64  # SMPL solver spatial transformer width (512 in LiveHPS)
    spatial_ff: int = 128
    solver_layers: int = 1
    solver_heads: int = 4
    normalisation: str = "trajectory"
    use_guidance: bool = True  # the distillation teacher (training only)
    optimizer: str = "kpo"
    kpo_window: int = 32
    translation: str = "kpo"
    dropout: float = 0.0  # attention dropout forces PyTorch's slow attention path on CPU
    # beyond the paper (models/frames.py; the paper: world, input)
    frame: str = "world"  # world | sensor: predict in the sensor-relative frame (window rotated about Z)
    solver_frame: str = "input"  # input | torso: the SMPL solver reads the joints in their torso frame

    @property
    def gru_units(self) -> int:
        """The tracker's GRU units per direction (``tracker_hidden``, else the paper's F / 2)."""
        return self.tracker_hidden or self.feature_dim // 2

    @property
    def pooled_dim(self) -> int:
        """The width of the tracker's max-pooled per-frame feature (``global_dim``, else F)."""
        return self.global_dim or self.feature_dim

    @property
    def joint_decoder_dims(self) -> tuple[int, ...]:
        """The joints decoder's hidden widths (``decoder_dims``, else the paper's F / 2, F / 4)."""
        return tuple(self.decoder_dims) or (self.feature_dim // 2, self.feature_dim // 4)

    def __post_init__(self) -> None:
        if self.normalisation not in ("trajectory", "frame", "sequence"):
            raise ValueError(f"normalisation {self.normalisation!r}: use trajectory, frame or sequence")
        if self.optimizer not in ("kpo", "short", "long", "none"):
            raise ValueError(f"optimizer {self.optimizer!r}: use kpo, short, long or none")
        if self.translation not in ("kpo", "average", "lip", "livehps"):
            raise ValueError(f"translation {self.translation!r}: use kpo, average, lip or livehps")
        if self.frame not in ("world", "sensor"):
            raise ValueError(f"frame {self.frame!r}: use world or sensor")
        if self.solver_frame not in ("input", "torso"):
            raise ValueError(f"solver_frame {self.solver_frame!r}: use input or torso")
        if self.tracker_hidden and self.normalisation != "trajectory" and 2 * self.tracker_hidden != self.feature_dim:
            raise ValueError(
                f"tracker_hidden {self.tracker_hidden}: without the trajectory fusion the GRU's two "
                f"directions are the feature, so it must be feature_dim / 2 = {self.feature_dim // 2}"
            )
        if self.translation in ("lip", "livehps") and self.optimizer == "none":
            raise ValueError(f"translation {self.translation!r} is trained with the KPO losses: it needs an optimizer")
