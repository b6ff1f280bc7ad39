"""The ``livehps`` command line. Subcommands appear as the features behind them work."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from livehps.body.io import ENV_VAR

app = typer.Typer(help="LiveHPS++: LiDAR human motion capture.", no_args_is_help=True, add_completion=False)
body_app = typer.Typer(help="The SMPL-format body model.", no_args_is_help=True)
app.add_typer(body_app, name="body")
motion_app = typer.Typer(help="Motion clips: import, inspect, render, catalogue.", no_args_is_help=True)
app.add_typer(motion_app, name="motion")

BodyModelOption = Annotated[
    Path | None,
    typer.Option(
        "--body-model",
        envvar=ENV_VAR,
        help="SMPL-format .npz/.pkl (e.g. SMPL_NEUTRAL.pkl); default: the embedded open model.",
    ),
]


def _load_body(path: Path | None):
    from livehps.body import BodyModel, BodyModelFileError

    try:
        return BodyModel.from_file(path)
    except BodyModelFileError as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error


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
    from livehps.motion import MotionFileError, load_clip

    try:
        return load_clip(path)
    except MotionFileError as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error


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
    mapping: Annotated[str, typer.Option(help="BVH joint names: cmu or mixamo.")] = "cmu",
    body_model: BodyModelOption = None,
) -> None:
    """Import a BVH, DeepMimic .txt, AMASS .npz or SURREAL .mat file as a clip on the body model."""
    from livehps.motion import MotionFileError, save_clip
    from livehps.motion.amass import import_surreal
    from livehps.motion.bvh import import_bvh
    from livehps.motion.deepmimic import import_deepmimic

    body = _load_body(body_model)
    try:
        if source.suffix.lower() == ".bvh":
            clip = import_bvh(source, body, mapping)
        elif source.suffix == ".txt":
            clip = import_deepmimic(source, body)
        elif source.suffix == ".mat":
            clip = import_surreal(source)
        else:
            clip = _load_clip(source)
    except MotionFileError as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error
    typer.echo(f"wrote {save_clip(clip, out)}: {clip.n_frames} frames at {clip.fps:g} Hz")


@motion_app.command("build")
def motion_build(
    out: Annotated[Path, typer.Option(help="Output folder for clips and index.json.")],
    fps: Annotated[float, typer.Option(help="Target frame rate (Hz).")] = 10.0,
    procedural: Annotated[int, typer.Option(help="Number of procedural clips.")] = 12,
    seed: int = 0,
    body_model: BodyModelOption = None,
) -> None:
    """Import every shipped clip plus a seeded procedural set; print totals by source."""
    from livehps.motion.catalogue import build_catalogue

    totals = build_catalogue(out, _load_body(body_model), fps=fps, n_procedural=procedural, seed=seed)
    typer.echo(f"{totals['clips']} clips, {totals['minutes']} minutes at {fps:g} Hz in {out}")
    for source, figures in totals["by_source"].items():
        typer.echo(f"  {source}: {figures['clips']} clips, {figures['minutes']:.2f} min")


@app.command("demo")
def demo(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out/demo"),
    body_model: BodyModelOption = None,
) -> None:
    """The most end-to-end job on the embedded defaults (grows with the project)."""
    from livehps.demo import run_demo

    for path in run_demo(out, _load_body(body_model)):
        typer.echo(f"wrote {path}")


def main() -> None:  # pragma: no cover - console entry
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    app()
