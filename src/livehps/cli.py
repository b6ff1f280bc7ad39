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
