"""``emoreact models``: which models ``react`` uses, and rebuilding the shipped ones.

    emoreact models                                   # each model react would load, and its origin
    emoreact models build --faces ../shared/faces/images --dest datasets/models   # = make models
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import click

from ..pipeline.errors import InputError
from ..pipeline.models import MODEL_KINDS, resolve_model, shipped_dir
from ._context import RunContext

#: the stage commands that make the shipped models, run in a scratch folder with the default
#: seed; "real" runs with configs/real_faces.toml over the defaults ({faces} is the folder of the
#: 140 real landmarked faces)
RECIPE: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("synthetic", ("prepare",)),
    ("synthetic", ("fit-aam",)),
    ("synthetic", ("train",)),
    ("synthetic", ("trajectory", "build", "--level-step", "0.5", "--no-plots")),
    ("synthetic", ("xinren", "collect")),
    ("synthetic", ("xinren", "fit-fk")),
    ("real", ("prepare", "--source", "pts", "{faces}")),
    ("real", ("fit-aam",)),
)
#: shipped file -> (scratch run, file the recipe leaves there)
PRODUCTS = {
    MODEL_KINDS["aam"].shipped_file: ("real", "aam.h5"),
    MODEL_KINDS["model"].shipped_file: ("synthetic", "model.h5"),
    MODEL_KINDS["trajectories"].shipped_file: ("synthetic", "trajectories.h5"),
    MODEL_KINDS["fk"].shipped_file: ("synthetic", "xinren_fk.h5"),
}


def real_faces_config() -> Path:
    """``configs/real_faces.toml``: the overlay the shipped real-face AAM is built with."""
    return Path(__file__).resolve().parent.parent / "configs" / "real_faces.toml"


def build_shipped_models(*, faces: Path, dest: Path, workdir: Path | None = None,
                         echo=lambda m: None) -> list[Path]:
    """Run :data:`RECIPE` in a scratch folder and copy the four models into ``dest``.

    Every step is the ordinary ``emoreact`` command in its own process, with single-threaded
    BLAS (the shipped files are compared bit for bit with rebuilds). Returns the written files.
    """
    faces = Path(faces)
    if not faces.is_dir() or not any(faces.glob("*.pts")):
        raise InputError(f"{faces}: no folder of images with .pts landmark files (the shipped "
                         "real-face model is built from ../shared/faces/images)")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        runs = {"synthetic": Path(tmp) / "synthetic", "real": Path(tmp) / "real"}
        for run, args in RECIPE:
            cmd = [sys.executable, "-m", "emoreact.cli.main", "--quiet", "--out", str(runs[run])]
            if run == "real":
                cmd += ["--config", str(real_faces_config())]
            cmd += [a.format(faces=faces) for a in args]
            echo(" ".join(["emoreact", *cmd[3:]]))
            r = subprocess.run(cmd, env=env, capture_output=True, text=True)
            if r.returncode:
                last = (r.stderr.strip().splitlines() or ["(no message)"])[-1]
                raise InputError(f"building the shipped models: `emoreact {' '.join(args)}` "
                                 f"failed: {last}")
        dest.mkdir(parents=True, exist_ok=True)
        written = []
        for name, (run, file) in PRODUCTS.items():
            target = dest / name
            shutil.copyfile(runs[run] / file, target.with_suffix(".h5.partial"))
            os.replace(target.with_suffix(".h5.partial"), target)
            written.append(target)
    return written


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
