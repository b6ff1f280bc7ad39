"""The ``livehps`` command line. Subcommands appear as the features behind them work."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated

import typer

from livehps.body.io import ENV_VAR
from livehps.models.refine import REFINE_BY_DEFAULT
from livehps.models.segmenter import GATE_BY_DEFAULT, SEGMENT_BY_DEFAULT
from livehps.models.windowing import MIRROR_BY_DEFAULT

app = typer.Typer(help="LiveHPS++: LiDAR human motion capture.", no_args_is_help=True, add_completion=False)
body_app = typer.Typer(help="The SMPL-format body model.", no_args_is_help=True)
app.add_typer(body_app, name="body")
motion_app = typer.Typer(help="Motion clips: import, inspect, render, catalogue.", no_args_is_help=True)
app.add_typer(motion_app, name="motion")
synth_app = typer.Typer(help="NoiseMotion-style synthesis: simulated LiDAR scans of people among objects.")
app.add_typer(synth_app, name="synth")

BodyModelOption = Annotated[
    Path | None,
    typer.Option(
        "--body-model",
        envvar=ENV_VAR,
        help="SMPL-format .npz/.pkl (e.g. SMPL_NEUTRAL.pkl); default: the embedded open model.",
    ),
]

RefineOption = Annotated[
    bool,
    typer.Option(
        help="Test-time refinement: fit pose, shape and translation of the whole sequence to the "
        "network's joints and the points (models/refine.py; more accurate on average, ~3x slower "
        "offline: off by default)."
    ),  # fmt: skip
]

MirrorOption = Annotated[
    bool,
    typer.Option(
        help="Also run every window on the scene mirrored left-right and average the two answers "
        "(models/windowing.py; more accurate, twice the network's work; on by default, not for "
        "models with IMU inputs)."
    ),  # fmt: skip
]

SegmentOption = Annotated[
    bool,
    typer.Option(
        help="Drop the points that the human segmenter judges not the person's (objects, passers-by) "
        "before the network (models/segmenter.py; beyond the paper)."
    ),  # fmt: skip
]
GateOption = Annotated[
    bool,
    typer.Option(
        help="With --segment, also drop the points far from the network's own body: the network runs "
        "on the segmented points twice more, each time the points farther than 0.18 m from its "
        "skeleton's bones go unless the segmenter is sure of them (models/segmenter.BodyGate; "
        "beyond the paper; off by default, not for models with IMU inputs)."
    ),  # fmt: skip
]
SegmenterOption = Annotated[
    Path | None, typer.Option(help="Segmenter checkpoint for --segment; default: the shipped one.")
]

CheckpointOption = Annotated[Path | None, typer.Option(help="Model checkpoint; default: the shipped model.")]
TopicOption = Annotated[
    str | None, typer.Option(help="PointCloud2 topic of a bag or MCAP (needed when it has several).")
]
MetaOption = Annotated[Path | None, typer.Option(help="Sensor metadata JSON of an Ouster .pcap.")]
SensorHeightOption = Annotated[
    float | None,
    typer.Option(
        help="Height of a level sensor above the ground (m): points in the sensor's frame get the "
        "ground at z = 0, as in training."
    ),  # fmt: skip
]


def _check_everyday_version(version: int | None) -> None:
    from livehps.motion.everyday import VERSIONS

    if version is not None and version not in VERSIONS:
        typer.echo(f"error: unknown --everyday-version {version}; one of {', '.join(map(str, VERSIONS))}", err=True)
        raise typer.Exit(2)


def _load_body(path: Path | None):
    from livehps.body import BodyModel

    return BodyModel.from_file(path)


@body_app.command("info")
def body_info(body_model: BodyModelOption = None) -> None:
    """Print the body model's sizes, height range over betas in [-3, 3], source and licence."""
    from livehps.body.stats import height_range

    body = _load_body(body_model)
    low, mean, high = height_range(body)
    typer.echo(f"file:      {body.data_path}")
    typer.echo(f"vertices:  {body.n_vertices}")
    typer.echo(f"faces:     {body.faces.shape[0]}")
    typer.echo(f"joints:    {body.n_joints}")
    typer.echo(f"betas:     {body.n_betas}")
    typer.echo(f"posedirs:  {'yes' if body.posedirs is not None else 'no'}")
    typer.echo(f"height:    {mean:.3f} m at betas = 0; {low:.3f} - {high:.3f} m over betas in [-3, 3] sigma")
    typer.echo(f"source:    {body.meta.get('source')}")
    typer.echo(f"licence:   {body.meta.get('licence')}")
    typer.echo(f"digest:    {body.digest}")


def _load_clip(path: Path):
    from livehps.motion import load_clip

    return load_clip(path)


@motion_app.command("info")
def motion_info(clip: Path, body_model: BodyModelOption = None) -> None:
    """Print a clip's length and quality measures (skating, penetration, limits, jitter)."""
    from livehps.motion.quality import measure

    motion = _load_clip(clip)
    quality = measure(motion, _load_body(body_model))
    typer.echo(f"clip:             {motion.name} ({motion.source}; licence: {motion.licence})")
    typer.echo(f"frames:           {quality.frames} at {motion.fps:g} Hz = {quality.seconds:.2f} s")
    typer.echo(f"foot skating:     {quality.foot_skating:.3f} m/s (feet in contact)")
    typer.echo(
        f"penetration:      mean {quality.penetration_mean * 1000:.1f} mm, max {quality.penetration_max * 1000:.1f} mm"
    )
    typer.echo(f"limit violations: {quality.limit_violations * 100:.1f} % of joint rotations")
    typer.echo(f"jitter:           {quality.jitter:.2f} x 10^2 m/s^3")


@motion_app.command("render")
def motion_render(
    clip: Path,
    out: Annotated[Path, typer.Option(help="Output .gif or .mp4.")],
    mode: Annotated[str, typer.Option(help="skeleton or mesh.")] = "skeleton",
    body_model: BodyModelOption = None,
) -> None:
    """Draw the posed body of a clip to a GIF/MP4."""
    from livehps.viz.motion import render_clip

    typer.echo(f"wrote {render_clip(_load_clip(clip), _load_body(body_model), out, mode=mode)}")


@motion_app.command("import")
def motion_import(
    source: Path,
    out: Annotated[Path, typer.Option(help="Output clip .npz.")],
    mapping: Annotated[
        str,
        typer.Option(
            help="BVH joint names: auto (the built-in table that fits), cmu, cmu-3dsmax, cmu-daz, iclone, mixamo, "
            "smpl (our export), or a YAML file of SMPL joint -> BVH joint names."
        ),
    ] = "auto",
    import_version: Annotated[
        int | None,
        typer.Option(
            help="BVH retargeting of that version (docs/motion.md); default the latest, 4 made the shipped "
            "model's training motion."
        ),
    ] = None,
    body_model: BodyModelOption = None,
) -> None:
    """Import a BVH, DeepMimic .txt, AMASS .npz or SURREAL .mat file as a clip on the body model."""
    from livehps.motion import save_clip
    from livehps.motion.catalogue import import_motion
    from livehps.motion.retarget import LATEST_IMPORT

    report: dict = {}
    clip = import_motion(source, _load_body(body_model), mapping, import_version=import_version or LATEST_IMPORT,
                         report=report)  # fmt: skip
    typer.echo(f"wrote {save_clip(clip, out)}: {clip.n_frames} frames at {clip.fps:g} Hz")
    if report.get("twisted") or report.get("spread") or report.get("clamped") or report.get("outside"):
        spread = (f"{report['spread']} frames re-solved inside them with their bones kept (the excess spread over "
                  "the neighbouring joints), " if report.get("spread") else "")  # fmt: skip
        clamped = (f"{report['clamped']} clamped into the limits (by up to {report['clamped_max_deg']:.1f} deg, "
                   f"median {report['clamped_median_deg']:.1f})" if report["clamped"] else "none clamped")  # fmt: skip
        left = (f"; {report['outside']} left outside them (by up to {report['outside_max_deg']:.1f} deg; import "
                "versions 7 and 8 bring them inside)" if report["outside"] else "")  # fmt: skip
        typer.echo(f"joint limits: {report['twisted']} joint-frames turned about their bone (joint positions kept), "
                   f"{spread}{clamped}{left}")  # fmt: skip


@motion_app.command("build")
def motion_build(
    out: Annotated[Path, typer.Option(help="Output folder for clips and index.json.")],
    fps: Annotated[float, typer.Option(help="Target frame rate (Hz).")] = 10.0,
    procedural: Annotated[int, typer.Option(help="Number of procedural clips (the synthesis configs': 24).")] = 24,
    everyday: Annotated[int, typer.Option(help="Generated everyday-activity clips, ~30 s each (720: 6 h).")] = 0,
    everyday_version: Annotated[
        int | None, typer.Option(help="Everyday generator version (docs/motion.md; default the latest).")
    ] = None,
    seed: int = 0,
    clips: Annotated[
        list[str] | None, typer.Option(help="Your own motion files or folders (BVH, AMASS .npz), repeatable.")
    ] = None,
    body_model: BodyModelOption = None,
) -> None:
    """Import every shipped clip, a seeded procedural set, generated everyday activity and your own
    clips; print totals by source."""
    from livehps.motion.catalogue import build_catalogue

    _check_everyday_version(everyday_version)
    totals = build_catalogue(out, _load_body(body_model), fps=fps, n_procedural=procedural, seed=seed,
                             clips=list(clips or []), n_everyday=everyday,
                             everyday_version=everyday_version)  # fmt: skip
    typer.echo(f"{totals['clips']} clips, {totals['frames']:,} frames ({totals['minutes']} minutes) at {fps:g} Hz "
               f"in {out}")  # fmt: skip
    for source, figures in totals["by_source"].items():
        typer.echo(f"  {source}: {figures['clips']} clips, {figures['frames']:,} frames, {figures['minutes']:.2f} min")


@motion_app.command("coverage")
def motion_coverage(
    clips: Annotated[
        list[str] | None, typer.Option(help="Motion files or folders to score against the whole library (repeatable).")
    ] = None,
    library: Annotated[
        list[str] | None, typer.Option(help="Motion files or folders added to the shipped library (repeatable).")
    ] = None,
    procedural: Annotated[int, typer.Option(help="Procedural clips in the library (the synthesis configs: 24).")] = 24,
    everyday: Annotated[int, typer.Option(help="Generated everyday-activity clips in the library (720: 6 h).")] = 0,
    everyday_version: Annotated[
        int | None, typer.Option(help="Everyday generator version (docs/motion.md; default the latest).")
    ] = None,
    layered: Annotated[
        int,
        typer.Option(help="Clips layering one real library clip's upper body over another's legs (ops.layer)."),
    ] = 0,
    arm_variants: Annotated[
        int, typer.Option(help="Library clips with another carriage of the arms (ops.vary_arms).")
    ] = 0,
    leave_one_out: Annotated[
        str,
        typer.Option(
            help="Score the library's own clips matching this pattern (e.g. 'deepmimic_*'), each "
            "against the library without its group (mirror, speed variants)."
        ),
    ] = "",  # fmt: skip
    fps: Annotated[float, typer.Option(help="Rate both are compared at (Hz).")] = 10.0,
    part: Annotated[
        str,
        typer.Option(
            help="Joints compared: all, lower (pelvis, legs), upper (spine, head, arms), or halves "
            "(each half from its own nearest frame: what layering upper over lower bodies could reach)."
        ),
    ] = "all",  # fmt: skip
    body_model: BodyModelOption = None,
) -> None:
    """Pose coverage: each frame's distance to the nearest library frame (mean per-joint error on
    the default body, pelvis position and heading removed), per clip and over all frames."""
    from fnmatch import fnmatch

    from livehps.motion import coverage
    from livehps.motion.catalogue import arm_variants as catalogue_arm_variants
    from livehps.motion.catalogue import layered_clips, library_clips, user_clips
    from livehps.synth.run import clip_group, layering_parents

    _check_everyday_version(everyday_version)
    if part not in coverage.PARTS:
        typer.echo(f"error: unknown --part {part!r}; one of {', '.join(coverage.PARTS)}", err=True)
        raise typer.Exit(2)
    if not clips and not leave_one_out:
        typer.echo("error: give --clips or --leave-one-out", err=True)
        raise typer.Exit(2)
    body = _load_body(body_model)
    shipped = library_clips(body, procedural, 0, clips=list(library or []), n_everyday=everyday,
                            everyday_version=everyday_version)  # fmt: skip
    if arm_variants:
        shipped += catalogue_arm_variants(shipped, arm_variants, body)
    if layered:
        shipped += layered_clips(layering_parents(shipped), layered, body, clip_group)
    queries = user_clips(list(clips), body, with_mirrors=False) if clips else []
    names = [clip.name for clip in shipped if fnmatch(clip.name, leave_one_out)] if leave_one_out else []
    if leave_one_out and not names:
        typer.echo(f"error: no library clip matches {leave_one_out!r}", err=True)
        raise typer.Exit(2)
    results = coverage.coverage(shipped, queries, body, fps, part) if queries else []
    if names:
        results += coverage.leave_one_out(shipped, names, body, clip_group, fps, part)
    frames = sum(clip.n_frames for clip in shipped)
    typer.echo(f"library: {len(shipped)} clips ({frames} frames at their own rates); distances in mm")
    typer.echo(f"{'clip':32s} {'frames':>6s} {'median':>7s} {'p90':>7s} {'>100mm':>7s}")
    for result in results:
        typer.echo(f"{result.name:32s} {len(result.distances_mm):6d} {result.median_mm:7.1f} {result.p90_mm:7.1f} "
                   f"{result.share_over_100mm:7.1%}")  # fmt: skip
    total = coverage.summary(results)
    typer.echo(f"{'all':32s} {total['frames']:6d} {total['median_mm']:7.1f} {total['p90_mm']:7.1f} "
               f"{total['share_over_100mm']:7.1%}")  # fmt: skip


@synth_app.callback(invoke_without_command=True)
def synth(
    ctx: typer.Context,
    config: Annotated[str | None, typer.Option(help="noisemotion, clean, freemotion-like or a YAML path.")] = None,
    out: Annotated[Path | None, typer.Option(help="Output folder (parts/, <split>.h5, manifest.json).")] = None,
    workers: Annotated[int, typer.Option(help="Worker processes (one core each).")] = 1,
    shard: Annotated[str, typer.Option(help="i/n: generate only this slice of the sequences.")] = "0/1",
    sequences: Annotated[
        str, typer.Option(help="Sequence counts of the splits to generate, e.g. train=8,val=2 (others: none).")
    ] = "",
    clips: Annotated[
        list[str] | None,
        typer.Option(
            help="Your own motion (BVH, AMASS .npz, clip .npz; a file or a folder, repeatable): "
            "added to the config's library and split by clip."
        ),
    ] = None,  # fmt: skip
    clips_test: Annotated[
        list[str] | None, typer.Option(help="Motion files or folders that form the test split (and only it).")
    ] = None,
    everyday: Annotated[
        int | None,
        typer.Option(help="Generated everyday-activity clips added to training (the config's everyday_clips)."),
    ] = None,
    body_model: BodyModelOption = None,
) -> None:
    """Generate (or resume) the splits of a synthesis config; merge each complete split."""
    if ctx.invoked_subcommand is not None:
        return
    if config is None or out is None:
        typer.echo(ctx.get_help())
        raise typer.Exit(2)
    from livehps.synth.run import load_synth_config, run

    overrides = {}
    if sequences:  # exactly the splits named: the config's other splits are not generated
        from livehps.synth.run import SPLITS

        try:
            counts = {k.strip(): int(v) for k, v in (item.split("=") for item in sequences.split(","))}
        except ValueError:
            raise typer.BadParameter(f"{sequences!r}: expected SPLIT=COUNT[,SPLIT=COUNT...], e.g. train=8,val=2",
                                     param_hint="--sequences") from None  # fmt: skip
        if set(counts) - set(SPLITS):
            raise typer.BadParameter(f"unknown split(s) {sorted(set(counts) - set(SPLITS))}; known: {list(SPLITS)}",
                                     param_hint="--sequences")  # fmt: skip
        overrides["sequences"] = dict.fromkeys(SPLITS, 0) | counts
    if everyday is not None:
        overrides["everyday_clips"] = everyday
    index, count = (int(v) for v in shard.split("/"))
    cfg = load_synth_config(config, overrides)
    cfg.clips = cfg.clips + [str(Path(c).resolve()) for c in clips or []]
    cfg.clips_test = cfg.clips_test + [str(Path(c).resolve()) for c in clips_test or []]
    merged = run(cfg, out, workers=workers, shard=(index, count), body_path=str(body_model) if body_model else None)
    for split, frames in merged.items():
        typer.echo(f"{split}: {frames} frames -> {out / (split + '.h5')}")
    if not merged:
        typer.echo("parts written; splits merge once every shard has finished (livehps synth merge DIR)")


@synth_app.command("merge")
def synth_merge(out: Path) -> None:
    """Join the parts written by all shards into <split>.h5 files."""
    from livehps.synth.run import config_of, merge

    for split, frames in merge(out, config_of(out)).items():
        typer.echo(f"{split}: {frames} frames -> {out / (split + '.h5')}")


@synth_app.command("stats")
def synth_stats(out: Path, plot: Annotated[Path | None, typer.Option(help="PNG of the statistics.")] = None) -> None:
    """Points per person vs distance, noise ratio and label shares of each split."""
    import numpy as np

    from livehps.lidar.raycast import LABEL_NAMES
    from livehps.synth.storage import SynthSplit
    from livehps.viz.scan import plot_statistics, split_statistics

    stats = {}
    for path in sorted(out.glob("*.h5")):
        split = SynthSplit(path)
        s = stats[path.stem] = split_statistics(split)
        typer.echo(f"{path.stem}: {split.n_sequences} sequences, {len(s['distance'])} frames, "
                   f"human points median {np.median(s['n_human']):.0f}, empty frames {(s['n_human'] == 0).mean():.1%}, "
                   f"noise ratio mean {s['noise_ratio'].mean():.2f}")  # fmt: skip
        for bucket in range(5, 30, 5):
            near = (s["distance"] >= bucket) & (s["distance"] < bucket + 5)
            if near.any():
                typer.echo(
                    f"  {bucket:2d}-{bucket + 5:2d} m: {np.median(s['n_human'][near]):6.0f} human points (median)"
                )
        shares = s["label_counts"] / max(s["label_counts"].sum(), 1)
        typer.echo("  labels: " + ", ".join(f"{LABEL_NAMES[i]} {shares[i]:.1%}" for i in range(len(shares))))
    if plot is not None and stats:
        typer.echo(f"wrote {plot_statistics(stats, plot)}")


@synth_app.command("render")
def synth_render(
    out: Path,
    output: Annotated[Path, typer.Option("--to", help="Output .gif or .mp4.")],
    split: str = "test",
    sequence: int = 0,
) -> None:
    """Draw one sequence's labelled crops (GIF/MP4)."""
    from livehps.synth.storage import SynthSplit
    from livehps.viz.scan import render_sequence

    typer.echo(f"wrote {render_sequence(SynthSplit(out / f'{split}.h5'), sequence, output)}")


@app.command("train")
def train_command(
    out: Annotated[Path, typer.Option(help="Run folder: checkpoint.pt, tensorboard/.")],
    config: Annotated[str, typer.Option(help="Train config name (configs/train) or YAML path.")] = "small",
    data: Annotated[str, typer.Option(help="Training data, comma-separated: <split>.h5 or SOURCE:PATH.")] = "",
    val: Annotated[str, typer.Option(help="Validation data, comma-separated (as --data).")] = "",
    resume: Annotated[bool, typer.Option(help="Continue from OUT/checkpoint.pt.")] = False,
    init: Annotated[
        str, typer.Option(help="Start from these weights (same architecture and model config): continued training.")
    ] = "",
    stop_after: Annotated[
        int | None, typer.Option(help="Stop after this step, with a checkpoint there (--resume goes on).")
    ] = None,
    body_model: BodyModelOption = None,
) -> None:
    """Train a model with the staged schedule (torchrun for several processes)."""
    from livehps.data.sources import resolve_data
    from livehps.train.loop import train, train_config

    body = _load_body(body_model)
    overrides = {}
    if data:
        overrides["train_data"] = resolve_data(data.split(","), out / "data", body)
    if val:
        overrides["val_data"] = resolve_data(val.split(","), out / "data", body)
    if init:
        overrides["init"] = init
    cfg = train_config(config, overrides)
    if not cfg.train_data:
        typer.echo("error: no training data (--data DIR/train.h5)", err=True)
        raise typer.Exit(2)
    result = train(cfg, out, resume=resume, body=body, stop_after=stop_after)
    typer.echo(" ".join(f"{key}={value:.4g}" for key, value in result.items()))


@app.command("train-segmenter")
def train_segmenter_command(
    out: Annotated[Path, typer.Option(help="Run folder: checkpoint.pt, log.jsonl, segmenter.pt at the end.")],
    data: Annotated[str, typer.Option(help="Training splits, comma-separated <split>.h5 (their raw labels).")],
    val: Annotated[str, typer.Option(help="Validation splits, comma-separated.")] = "",
    config: Annotated[str, typer.Option(help="Train config name (configs/train) or YAML path.")] = "segmenter",
    resume: Annotated[bool, typer.Option(help="Continue from OUT/checkpoint.pt.")] = False,
    init: Annotated[str, typer.Option(help="Start from this segmenter's weights ('shipped' or a segmenter.pt).")] = "",
) -> None:
    """Train the human segmenter that drops non-human points before the network (``--segment``)."""
    from livehps.train.segmenter import segmenter_train_config, train_segmenter

    overrides = {"train_data": [p for p in data.split(",") if p], "val_data": [p for p in val.split(",") if p]}
    if init:
        overrides["init"] = init
    result = train_segmenter(segmenter_train_config(config, overrides), out, resume=resume)
    typer.echo(" ".join(f"{key}={value:.4g}" for key, value in result.items()))


def _methods(checkpoints: str, body) -> dict:
    """``name=path,path,...`` -> {name: model}; a bare path is named by its architecture."""
    from livehps.models.checkpoint import load_checkpoint, model_from_checkpoint

    methods = {}
    for item in (c for c in checkpoints.split(",") if c):
        name, _, path = item.rpartition("=")
        name = name or load_checkpoint(path, body)["architecture"]
        methods[name] = model_from_checkpoint(path, body)
    return methods


@app.command("eval")
def eval_command(
    data: Annotated[str, typer.Option(help="Test data, comma-separated: <split>.h5 or SOURCE:PATH.")],
    checkpoint: Annotated[
        str | None,
        typer.Option(
            help="Checkpoints, comma-separated, each [NAME=]PATH; default: the shipped model; '' for "
            "none (only --trivial)."
        ),  # fmt: skip
    ] = None,
    paper_compatible: Annotated[bool, typer.Option(help="The LiveHPS code's metric definitions.")] = False,
    out: Annotated[Path | None, typer.Option(help="Write table.md/.csv, results.json and plots here.")] = None,
    trivial: Annotated[
        str,
        typer.Option(
            help="Training splits (comma-separated .h5) whose mean pose gives the "
            "two trivial baselines' rows (eval/trivial.py); empty: none."
        ),
    ] = "",
    refine: RefineOption = REFINE_BY_DEFAULT,
    mirror: MirrorOption = MIRROR_BY_DEFAULT,
    segment: SegmentOption = SEGMENT_BY_DEFAULT,
    segmenter: SegmenterOption = None,
    gate: GateOption = GATE_BY_DEFAULT,
    render: Annotated[
        str,
        typer.Option(
            help="Sequence indices (comma-separated) to draw, predicted mesh over "
            "the ground truth, under OUT/renders (needs --out)."
        ),
    ] = "",
    save_predictions: Annotated[
        Path | None,
        typer.Option(
            help="Write every sequence's predicted and ground-truth poses, betas, translation and "
            "joints here (.npz per sequence; keys in DIR/README.md)."
        ),  # fmt: skip
    ] = None,
    body_model: BodyModelOption = None,
) -> None:
    """Evaluate methods on splits: the paper's Table 1 (J/V Err PS and PST, Ang/Accel Err, Jitter...)."""
    import tempfile

    from livehps.capture import DEFAULT_CHECKPOINT
    from livehps.data.sources import resolve_data
    from livehps.eval.evaluate import evaluate_detailed
    from livehps.eval.report import markdown_table, split_label, write_report
    from livehps.synth.storage import SynthSplit

    body = _load_body(body_model)
    methods = _methods(f"LiveHPS++ (shipped)={DEFAULT_CHECKPOINT}" if checkpoint is None else checkpoint, body)
    if refine:
        from livehps.models.refine import Refinement

        for model in methods.values():
            model.refinement = Refinement()
    for name, model in methods.items():
        model.mirror = mirror and not model.uses_imu
        if mirror and model.uses_imu:  # LIP's IMU readings have no mirror image here
            print(f"{name}: not mirrored (--mirror needs a model whose only inputs are the points)")
    if segment or segmenter:
        from livehps.models.segmenter import BodyGate, load_segmenter

        for model in methods.values():
            model.use_segmenter(load_segmenter(segmenter))
            model.gate = BodyGate() if gate and not model.uses_imu else None
    if trivial:
        from livehps.eval.trivial import trivial_baselines

        methods |= trivial_baselines([p for p in trivial.split(",") if p], body)
    with tempfile.TemporaryDirectory() as cache:
        paths = resolve_data(data.split(","), Path(cache), body)
        results = {name: {split_label(path): evaluate_detailed(model, SynthSplit(path), paper_compatible)
                          for path in paths} for name, model in methods.items()}  # fmt: skip
    definitions = "paper-compatible (LiveHPS code)" if paper_compatible else "standard"
    note = f"Metrics: {definitions} definitions; frame-weighted means over sequences."
    typer.echo(markdown_table(results, note))
    if save_predictions is not None:
        from livehps.eval.report import write_predictions

        written = write_predictions(results, save_predictions)
        typer.echo(f"wrote {len(written) - 1} prediction files and {written[0]}")
    if out is not None:
        for path in write_report(results, out, note):
            typer.echo(f"wrote {path}")
        if render:
            from livehps.eval.evaluate import render_sequences

            sequences = [int(k) for k in render.split(",") if k]
            for name, model in methods.items():
                for path in paths:
                    for written in render_sequences(model, SynthSplit(path), sequences, out / "renders", name):
                        typer.echo(f"wrote {written}")


@app.command("diagnose")
def diagnose_command(
    checkpoint: CheckpointOption = None,
    data: Annotated[str, typer.Option(help="Splits, comma-separated <split>.h5.")] = "",
    segment: SegmentOption = SEGMENT_BY_DEFAULT,
    segmenter: SegmenterOption = None,
    gate: GateOption = GATE_BY_DEFAULT,
    body_model: BodyModelOption = None,
) -> None:
    """Where the heading is lost: refined joints vs SMPL joints vs SMPL root, tilt, heading spread."""
    from livehps.capture import load_model
    from livehps.eval.diagnose import heading_report
    from livehps.synth.storage import SynthSplit

    body = _load_body(body_model)
    model = load_model(checkpoint, body, segment=segmenter or segment, gate=gate)
    for path in (p for p in data.split(",") if p):
        report = heading_report(model, SynthSplit(path))
        typer.echo(f"{path}: " + ", ".join(f"{key}={value:.3g}" for key, value in report.items()))


@app.command("curves")
def curves_command(
    runs: Annotated[str, typer.Argument(help="Training output folders, comma-separated, each [NAME=]DIR.")],
    out: Annotated[Path, typer.Option(help="PNG to write.")] = Path("curves.png"),
) -> None:
    """Learning curves: validation J Err (PS), Ang Err and Jitter against steps and wall-clock."""
    from livehps.eval.curves import plot_curves

    named = {}
    for item in (r for r in runs.split(",") if r):
        name, _, path = item.rpartition("=")
        named[name or Path(path).name] = path
    typer.echo(f"wrote {plot_curves(named, out)}")


data_app = typer.Typer(help="Datasets: check a copy of a real dataset.", no_args_is_help=True)
app.add_typer(data_app, name="data")


@data_app.command("check")
def data_check(
    spec: Annotated[str, typer.Argument(help="SOURCE:PATH, e.g. sloper4d:seq003_labels.pkl (sources: see docs).")],
    body_model: BodyModelOption = None,
) -> None:
    """Validate a user's copy of a dataset (files, keys, shapes, frame counts, NaNs) and summarise it."""
    from livehps.data.sources import check

    summary = check(spec, _load_body(body_model))
    typer.echo(f"{spec}: OK: {summary['sequences']} sequences, {summary['frames']} frames at {summary['fps']} Hz, "
               f"median {summary['points_per_frame_median']:.0f} points per frame, {summary['empty_frames']} empty "
               f"frames, shortest sequence {summary['shortest_sequence']} frames")  # fmt: skip


@app.command("ablate")
def ablate_command(
    out: Annotated[Path, typer.Option(help="Output folder: one run per variant, ablation.md/.json, plots.")],
    data: Annotated[str, typer.Option(help="Training split files, comma-separated.")],
    test: Annotated[str, typer.Option(help="Test split files, comma-separated.")],
    config: Annotated[str, typer.Option(help="Train config (the budget every variant gets).")] = "small",
    variants: Annotated[str, typer.Option(help="Comma-separated Table 2 variants (default: all).")] = "",
    window_sizes: Annotated[str, typer.Option(help="KPO windows to study, e.g. 1,4,8,16,32.")] = "",
    body_model: BodyModelOption = None,
) -> None:
    """Train and evaluate the paper's ablations (Table 2) and the window-size study at one budget."""
    from livehps.train.ablate import VARIANTS, run_ablation
    from livehps.train.loop import train_config

    chosen = [v for v in variants.split(",") if v] or None
    unknown = [v for v in chosen or [] if v not in VARIANTS]
    if unknown:
        typer.echo(f"error: unknown variant(s) {unknown}; known: {list(VARIANTS)}", err=True)
        raise typer.Exit(2)
    base = train_config(config, {"train_data": data.split(",")})
    sizes = tuple(int(w) for w in window_sizes.split(",") if w)
    run_ablation(base, test.split(","), out, chosen, sizes, _load_body(body_model))
    typer.echo((out / "ablation.md").read_text())


@app.command("capture")
def capture_command(
    source: Annotated[
        Path,
        typer.Argument(
            help="A folder of per-frame clouds, a .npz/.h5 sequence, a ROS bag "
            "(.bag, ROS 2 folder, .db3), .mcap or Velodyne/Ouster .pcap."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Output folder.")],
    checkpoint: CheckpointOption = None,
    fps: Annotated[float, typer.Option(help="Frame rate when timestamps are not in the input (Hz).")] = 10.0,
    crop: Annotated[bool, typer.Option(help="Raw full scans: find, track and crop every person.")] = False,
    formats: Annotated[str, typer.Option(help="Comma-separated: npz, bvh, glb.")] = "npz,bvh,glb",
    meshes: Annotated[str | None, typer.Option(help="Also write per-frame meshes: ply or obj.")] = None,
    stride: Annotated[int | None, typer.Option(min=1, help="Frames between overlapping windows (default L/2).")] = None,
    refine: RefineOption = REFINE_BY_DEFAULT,
    mirror: MirrorOption = MIRROR_BY_DEFAULT,
    segment: SegmentOption = SEGMENT_BY_DEFAULT,
    segmenter: SegmenterOption = None,
    gate: GateOption = GATE_BY_DEFAULT,
    topic: TopicOption = None,
    meta: MetaOption = None,
    sensor_height: SensorHeightOption = None,
    overwrite: Annotated[bool, typer.Option(help="Replace the outputs of an earlier run in OUT.")] = False,
    body_model: BodyModelOption = None,
) -> None:
    """Capture SMPL motion (pose, shape, translation) from a LiDAR recording."""
    from livehps.capture import load_model, people_and_segments, read_input
    from livehps.capture.export import check_outputs, write_outputs
    from livehps.capture.pipeline import capture_sequence

    body = _load_body(body_model)
    check_outputs(out, tuple(f for f in formats.split(",") if f), meshes, overwrite)
    sequence = read_input(source, fps, topic, meta, sensor_height)
    model = load_model(checkpoint, body, refine, segmenter or segment, mirror, gate)
    parts = people_and_segments(sequence, crop)
    typer.echo(f"{source}: {len(sequence)} frames at {sequence.fps:.3g} Hz; {len(parts)} part(s) to capture "
               f"({', '.join(stem for stem, _ in parts)})")  # fmt: skip
    total_frames, total_seconds = 0, 0.0
    for stem, person in parts:
        result = capture_sequence(model, person, stride)
        written = write_outputs(result, person.frames, person.timestamps, out, stem, body,
                                tuple(f for f in formats.split(",") if f), meshes)  # fmt: skip
        total_frames += result.n_frames
        total_seconds += result.stats["seconds"]
        for note in result.notes:
            typer.echo(f"  note: {note}")
        typer.echo(f"  {stem}: {result.n_frames} frames ({result.stats['missing']} missing, "
                   f"{result.stats['empty']} empty) -> {', '.join(p.name for p in written[:4])}")  # fmt: skip
    typer.echo(f"done: {total_frames} frames, {len(parts)} part(s), {total_frames / max(total_seconds, 1e-9):.0f} "
               f"frames/s captured, outputs in {out}")  # fmt: skip


@app.command("render")
def render_command(
    result: Annotated[Path, typer.Argument(help="A motion .npz written by livehps capture.")],
    out: Annotated[Path, typer.Option(help="Output video .mp4 or .gif (a BEV .png is written beside it).")],
    body_model: BodyModelOption = None,
) -> None:
    """Video of a capture: points and mesh side by side, and the bird's-eye-view trajectory."""
    from livehps.viz.capture import load_result, render_capture, save_bev

    if not result.exists():
        typer.echo(f"error: {result}: no such file", err=True)
        raise typer.Exit(2)
    body = _load_body(body_model)
    typer.echo(f"wrote {render_capture(result, out, body)}")
    loaded = load_result(result)
    typer.echo(f"wrote {save_bev({'captured pelvis': loaded['joints'][:, 0]}, out.with_suffix('.bev.png'))}")


@app.command("stream")
def stream_command(
    source: Annotated[
        str,
        typer.Argument(
            help="A folder being written, udp://HOST:PORT, tcp://HOST:PORT, or a "
            "recording (bag, .mcap, .pcap) replayed at its own rate."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Output folder: stream.npz (AMASS-style) when the stream ends.")],
    checkpoint: CheckpointOption = None,
    formats: Annotated[
        str, typer.Option(help="Also export when the stream ends, as capture does: bvh, glb (comma-separated).")
    ] = "",
    overwrite: Annotated[bool, typer.Option(help="With --formats: replace an earlier run's exports in OUT.")] = False,
    fps: Annotated[float, typer.Option(help="Frame rate of a folder source (Hz).")] = 10.0,
    idle_timeout: Annotated[float, typer.Option(help="Stop after this many seconds without a frame.")] = 5.0,
    max_frames: Annotated[int, typer.Option(help="Stop after this many frames (0: no limit).")] = 0,
    every_frame: Annotated[bool, typer.Option(help="A pose for every frame even when falling behind.")] = False,
    threads: Annotated[int, typer.Option(help="Torch threads (1 keeps latency spikes lowest).")] = 1,
    rate: Annotated[
        float, typer.Option(help="Replay speed of a recording (1: real time; 0: as fast as it decodes).")
    ] = 1.0,
    segment: SegmentOption = SEGMENT_BY_DEFAULT,
    segmenter: SegmenterOption = None,
    topic: TopicOption = None,
    meta: MetaOption = None,
    sensor_height: SensorHeightOption = None,
    body_model: BodyModelOption = None,
) -> None:
    """Live capture: poses for frames as they arrive (causal sliding window), with latency figures.

    When processing falls behind, frames that queued up join the window but only the newest gets
    a pose (bounded latency); --every-frame poses all of them instead."""
    import signal

    import torch

    from livehps.capture import load_model
    from livehps.capture.export import check_outputs, writable_folder, write_outputs
    from livehps.capture.stream import StreamCapture, StreamStats, latency_summary, run_stream, source_frames

    def terminate(signum, frame):  # SIGTERM like Ctrl-C: the result is written on the way out
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    torch.set_num_threads(threads)  # a batch-1 window gains little from a pool that the reader thread preempts
    body = _load_body(body_model)
    exports = tuple(f for f in formats.split(",") if f and f != "npz")  # stream.npz is written anyway
    # checked before listening: stream.npz is rewritten as poses arrive, the exports come at the end
    check_outputs(out, exports, None, overwrite) if exports else writable_folder(out)
    capture = StreamCapture(load_model(checkpoint, body, segment=segmenter or segment, gate=False))  # no gate live
    notes: list[str] = []
    stats = StreamStats()
    recording = {"topic": topic, "meta": meta, "sensor_height": sensor_height, "notes": notes}
    frames = source_frames(source, fps, idle_timeout, rate=rate, recording=recording, stats=stats)
    interrupted = False
    try:
        record = run_stream(capture, frames, out / "stream.npz", fps, every_frame, max_frames)
    except KeyboardInterrupt:
        interrupted, record = True, None
    if record is None or not record.poses:
        written = (out / "stream.npz").exists()
        if interrupted:
            typer.echo(f"interrupted{': poses so far in ' + str(out / 'stream.npz') if written else ''}", err=True)
            raise typer.Exit(130)
        typer.echo(f"error: {source}: no frame arrived within {idle_timeout:g} s", err=True)
        raise typer.Exit(2)
    for note in notes:
        typer.echo(f"  note: {note}")
    if stats.dropped:
        typer.echo(f"  skipped (not frames): {stats.summary()}")
    summary = latency_summary(record.latencies)
    typer.echo(f"{summary['frames']} frames posed of {record.received} received; processing latency median "
               f"{summary['median_ms']:.1f} ms, p99 {summary['p99_ms']:.1f} ms -> {out / 'stream.npz'}")  # fmt: skip
    if exports:
        for path in write_outputs(record.result(fps), None, None, out, "stream", body, exports):
            typer.echo(f"  wrote {path}")


@app.command("view")
def view_command(
    result: Annotated[Path, typer.Argument(help="A motion .npz written by livehps capture.")],
    port: Annotated[int, typer.Option(help="Web viewer port.")] = 8080,
    host: Annotated[str, typer.Option(help="Interface to serve on (0.0.0.0 for other machines).")] = "127.0.0.1",
    body_model: BodyModelOption = None,
) -> None:
    """Interactive web viewer (viser): points, mesh, skeleton, trajectory, with a timeline."""
    import time

    from livehps.viz.viewer import CaptureViewer

    if not result.exists():
        typer.echo(f"error: {result}: no such file", err=True)
        raise typer.Exit(2)
    viewer = CaptureViewer(result, _load_body(body_model), host, port)
    typer.echo(f"viewer on http://{host}:{viewer.port} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        viewer.close()


@app.command("demo")
def demo(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out/demo"),
    checkpoint: CheckpointOption = None,
    body_model: BodyModelOption = None,
) -> None:
    """Capture the shipped demo recording with the shipped model: exports, pictures, metrics vs GT."""
    import time

    from livehps.demo import DEMO_SEQUENCE, run_demo

    started = time.perf_counter()
    written, metrics = run_demo(out, _load_body(body_model), checkpoint)
    for path in written:
        typer.echo(f"wrote {path}")
    typer.echo(f"demo ({DEMO_SEQUENCE.name}, {metrics['frames']} frames, standard metrics):")
    typer.echo(f"  J/V Err (PS)  {metrics['j_err_ps']:.1f} / {metrics['v_err_ps']:.1f} mm   "
               f"J/V Err (PST) {metrics['j_err_pst']:.1f} / {metrics['v_err_pst']:.1f} mm")  # fmt: skip
    typer.echo(f"  Ang Err {metrics['ang_err']:.1f} deg   Accel Err {metrics['accel_err']:.2f} m/s^2   "
               f"Jitter {metrics['jitter']:.2f} (GT {metrics['gt_jitter']:.2f}) x 10^2 m/s^3   "
               f"translation {metrics['trans_err']:.1f} mm")  # fmt: skip
    typer.echo(f"done in {time.perf_counter() - started:.0f} s")


USER_ERRORS = (ValueError, OSError, RuntimeError)  # the project's errors derive from these; their message says where


def _one_line_errors(command):
    """A command whose user-facing errors print ``error: <message>`` (one line) and exit 2."""

    @functools.wraps(command)
    def run(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except typer.Exit:
            raise
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None
        except USER_ERRORS as error:
            message = " ".join(str(error).split()) or type(error).__name__
            typer.echo(f"error: {message}", err=True)
            raise typer.Exit(2) from None

    return run


def _install_error_handler(*apps: typer.Typer) -> None:
    """One handler for every command of every sub-app (the per-command ones stay as they are)."""
    for each in apps:
        for info in each.registered_commands:
            info.callback = _one_line_errors(info.callback)
        if each.registered_callback is not None and each.registered_callback.callback is not None:
            each.registered_callback.callback = _one_line_errors(each.registered_callback.callback)  # synth
        _install_error_handler(*(group.typer_instance for group in each.registered_groups))


_install_error_handler(app)


def main() -> None:
    from livehps.runtime import keep_freed_memory

    keep_freed_memory()  # training and capture without page faults on every large tensor (runtime.py)
    app()


if __name__ == "__main__":  # python -m livehps.cli
    main()
