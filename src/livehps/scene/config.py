"""The synthesis config (``configs/synth/*.yaml``): sensor, person, objects, crop, splits."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class StaticObjects:
    count: tuple[int, int] = (0, 0)  # objects per sequence, inclusive range
    contact_prob: float = 0.5  # share placed touching the person's hand or foot path
    near_m: tuple[float, float] = (0.3, 1.2)  # gap to the person's path when not in contact
    sources: dict[str, float] = field(default_factory=lambda: {"primitive": 1.0, "pybullet": 1.0, "random_urdf": 1.0})
    scale: tuple[float, float] = (0.8, 1.25)  # the paper's scaling augmentation


@dataclass
class DynamicObjects:
    count: tuple[int, int] = (0, 0)
    kinds: dict[str, float] = field(default_factory=lambda: {"person": 1.0, "ball": 1.0, "cart": 1.0})
    pass_m: tuple[float, float] = (0.3, 1.5)  # closest approach to the person


@dataclass
class Crop:
    """The upstream detector's box around the person's noisy track (as Sloper4D's cropping)."""

    half_width_m: tuple[float, float] = (0.55, 0.8)
    height_m: float = 2.3
    track_noise_m: float = 0.08  # sigma of the smooth error of the tracked box centre
    ground_margin_m: tuple[float, float] = (-0.03, 0.05)  # box floor above the ground: some ground survives


@dataclass
class SynthConfig:
    name: str = "noisemotion"
    seed: int = 0  # scenes: every sequence is seeded by (seed, split, index)
    # the clip library's procedural clips and the clip -> split assignment: shared by every config,
    # so that a test clip of one config is never a training clip of another
    split_seed: int = 0
    sensor: str = "os1-128"
    frames_per_sequence: int = 64
    sequences: dict[str, int] = field(default_factory=lambda: {"train": 32, "val": 4, "test": 4})
    split_ratio: dict[str, float] = field(default_factory=lambda: {"train": 0.7, "val": 0.15, "test": 0.15})
    distance_m: tuple[float, float] = (5.0, 25.0)
    betas_sigma: float = 1.0
    # how each sequence is put on the floor (motion/retarget.ground): "lowest" vertex (the shipped
    # default's data) or the feet's "contacts" (a crouch or a glitch below the feet floats nothing)
    grounding: str = "lowest"
    procedural_clips: int = 24
    # generated everyday-activity clips (motion/everyday.py, ~30 s each; 720 = 6 h), train only:
    # synthetic coverage, as the random-joint clips; 0 in the shipped configs (the shipped model's data)
    everyday_clips: int = 0
    everyday_version: int = 5  # what the generator makes of each seed (motion/everyday.VERSIONS); shipped configs: 4
    # clips layering one captured training clip's upper body over another's legs (motion/ops.layer), train only
    layered_clips: int = 0
    # training clips with another carriage of the arms (motion/ops.vary_arms), train only
    arm_variants: int = 0
    # clip groups unlike any everyday motion: the ood split (reported apart, never trained on)
    ood_clips: list[str] = field(default_factory=lambda: [
        "deepmimic_backflip", "deepmimic_cartwheel", "deepmimic_crawl", "deepmimic_roll",
        "deepmimic_getup_facedown", "deepmimic_getup_faceup"])  # fmt: skip
    # the user's own motion (files or folders: BVH, AMASS .npz, our clips), split by clip with the rest
    clips: list[str] = field(default_factory=list)
    clips_test: list[str] = field(default_factory=list)  # motion files that form the test split, and only it
    # how BVH files are retargeted (motion/retarget.IMPORT_OPTIONS); the shipped configs keep 4, their model's data
    import_version: int = 8
    # clip groups (fnmatch patterns) that only train: synthetic coverage, not an activity to score
    train_only_clips: list[str] = field(default_factory=list)
    # regexes: clips whose names match one with equal captured groups share a split (e.g. dance partners)
    same_split: list[str] = field(default_factory=list)
    static: StaticObjects = field(default_factory=StaticObjects)
    dynamic: DynamicObjects = field(default_factory=DynamicObjects)
    occluder_prob: float = 0.0
    crop: Crop = field(default_factory=Crop)
    sweep_substeps: int = 1  # >1: the scene moves during the sweep (rays binned by time)
    n_points: int = 256
    shapenet_dir: str = ""
