"""``emoreact models``: which models ``react`` uses, and rebuilding the shipped ones.

    emoreact models                                   # each model react would load, and its origin
    emoreact models build --faces ../shared/faces/images --dest datasets/models   # = make models
"""

from __future__ import annotations

from pathlib import Path

import click

from ..pipeline.models import MODEL_KINDS, build_shipped_models, resolve_model, shipped_dir
from ._context import RunContext

@click.group("models", invoke_without_command=True)
@click.pass_context
def models(cctx: click.Context) -> None:
    """List the models react would use (and from where), or rebuild the shipped ones."""
    if cctx.invoked_subcommand is not None:
        return
    ctx: RunContext = cctx.obj
    for key in MODEL_KINDS:
        r = resolve_model(key, out=ctx.path())
        ctx.echo(f"{key:13s} {r.origin:8s} {r.path}")


@models.command("build")
@click.option("--faces", type=click.Path(file_okay=False, path_type=Path),
              default=Path("../shared/faces/images"), show_default=True,
              help="The real landmarked faces (.png + .pts) the real-face AAM is built from.")
@click.option("--dest", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Where to write the models (default: the package's datasets/models/).")
@click.pass_obj
def build(ctx: RunContext, faces: Path, dest: Path | None) -> None:
    """Rebuild the shipped models (what `make models` runs)."""
    out = build_shipped_models(faces=faces, dest=dest or shipped_dir(),
                               echo=(lambda m: None) if ctx.quiet else
                               (lambda m: click.echo(f"  {m}", err=True)))
    ctx.echo(f"models: wrote {', '.join(str(p) for p in out)}")
