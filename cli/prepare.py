"""``emoreact prepare``: make ``dataset.h5`` — synthetic faces (default) or a real data set.

    emoreact prepare                         # synthetic faces -> <out>/dataset.h5 + contact sheet
    emoreact prepare --source pts DIR        # images + iBUG .pts files
    emoreact prepare --source cmu DIR        # CMU Face Images (PGM, no landmarks)
    emoreact prepare --source imm DIR        # IMM face database (.asf, 58 points)
    emoreact prepare --source pts DIR --augment 4   # + 4 augmented copies per real face
    emoreact prepare video OUT.mp4           # one synthetic person following a level schedule
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ..pipeline.artefacts import is_current, read_header
from ..pipeline.dataset import SCHEMA, SPLITS, write_dataset
from ..pipeline.errors import ArtefactError, ConfigError, InputError
from ._context import RunContext

DATASET = "dataset.h5"
SHEET = "dataset_contact_sheet.png"


@click.group(invoke_without_command=True)
@click.option("--source", nargs=2, type=(click.Choice(["pts", "cmu", "imm"]), click.Path()),
              default=None, metavar="KIND DIR",
              help="Import a real data set instead: pts (images + iBUG .pts), cmu (CMU Face "
                   "Images PGMs) or imm (IMM .asf), from folder DIR.")
@click.option("--subjects", type=int, default=None, help="Synthetic people [prepare] subjects.")
@click.option("--per-subject", "images_per_subject", type=int, default=None,
              help="Synthetic images per person [prepare] images_per_subject.")
@click.option("--size", "image_size", type=int, default=None,
              help="Image side in px [prepare] image_size (crop size for pts/imm imports).")
@click.option("--color/--gray", "color", default=None, help="BGR colour or grey images.")
@click.option("--cmu-scale", type=click.Choice(["1", "2", "4"]), default=None,
              help="CMU: which scale to import (default the finest present).")
@click.option("--augment", type=int, default=None, metavar="N",
              help="With --source pts|imm: add N augmented copies of every real face (mirror, "
                   "jitter, photometric, expression transfer; [prepare] augment*).")
@click.option("--force", is_flag=True, help="Rebuild or re-import even if dataset.h5 is current.")
@click.pass_context
def prepare(cctx: click.Context, source, subjects, images_per_subject, image_size, color,
            cmu_scale, augment, force) -> None:
    """Make <out>/dataset.h5: synthetic faces (default) or import real ones (--source)."""
    if cctx.invoked_subcommand is not None:
        if source is not None or augment is not None:
            raise click.UsageError("--source and --augment do not apply to 'prepare video'")
        return
    ctx: RunContext = cctx.obj
    cfg = ctx.stage_config("prepare", {"subjects": subjects, "images_per_subject": images_per_subject,
                                       "image_size": image_size, "color": color,
                                       "augment": augment})
    for key in ("subjects", "images_per_subject", "image_size"):
        if int(cfg[key]) < 1:
            raise ConfigError(f"--{key.replace('_', '-')} must be at least 1, got {cfg[key]}")
    _check_augment(cfg, None if source is None else source[0])
    out = ctx.path(DATASET)
    if source is not None and (subjects is not None or images_per_subject is not None):
        ctx.warn("--subjects and --per-subject apply to synthetic faces only; ignored with --source")
    if source is None:
        _synthetic(ctx, cfg, out, force)
    else:
        _import(ctx, cfg, out, source, cmu_scale, force)


def _check_augment(cfg: dict, kind: str | None) -> None:
    """``augment`` (copies per real face) and the ``augment_*`` keys, checked before any work."""
    from ..pipeline.augment import AugmentSettings

    n = cfg["augment"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ConfigError("--augment (or [prepare] augment) must be a whole number >= 0, "
                          f"got {n!r}")
    settings = AugmentSettings.from_config(cfg)
    if n > 0 and kind not in ("pts", "imm"):
        what = ("synthetic faces (no --source)" if kind is None
                else f"--source {kind} (no landmarks)")
        raise ConfigError(f"--augment (or [prepare] augment) needs landmarked real faces "
                          f"(--source pts or imm), not {what}")
    if n > 0 and kind == "imm" and settings.needs_68_points:
        raise ConfigError("--augment with --source imm (58 points): mirroring and expression "
                          "transfer need the 68-point iBUG markup; set [prepare] augment_mirror = "
                          "false and augment_expression_fraction = 0")


def _dataset_keys(cfg: dict, augmenting: bool = False) -> dict:
    """The [prepare] keys stored in (and checked against) dataset.h5: all but ``video_*``, which
    shape only `prepare video` — changing them must not make dataset.h5, and every stage after
    it, stale — nor ``augment*`` unless real faces are augmented (a synthetic or plain import
    does not depend on them)."""
    return {k: v for k, v in cfg.items() if not k.startswith("video_")
            and (augmenting or not k.startswith("augment"))}


def _summary(ds) -> str:
    counts = [len(np.unique(ds.subject[ds.split == k])) for k in range(len(SPLITS))]
    h, w = ds.image_size
    return (f"{ds.n} faces {w}x{h} {'colour' if ds.is_color else 'grey'}, "
            f"{len(np.unique(ds.subject))} subjects: "
            + " / ".join(f"{c} {s}" for c, s in zip(counts, SPLITS)))


def _synthetic(ctx: RunContext, cfg: dict, out: Path, force: bool) -> None:
    from ..pipeline.faces import contact_sheet, render_dataset, shape_modes_path

    config = {"prepare": _dataset_keys(cfg)}
    sheet = ctx.path(SHEET)
    shipped = [shape_modes_path()]  # rebuilt identity modes make the data set stale
    if not force and is_current(out, SCHEMA, config, shipped, seed=ctx.seed) and \
            (sheet.exists() or not int(cfg["contact_sheet"])):
        ctx.echo(f"prepare: {out} is current (same config and seed); use --force to rebuild")
        return
    ds = render_dataset(cfg, ctx.rng(1), progress=ctx.progress)
    write_dataset(out, ds, config=config, seed=ctx.seed, inputs=shipped)
    msg = f"prepare: wrote {out} ({_summary(ds)})"
    if int(cfg["contact_sheet"]) > 0:
        contact_sheet(ds, sheet, n=int(cfg["contact_sheet"]))
        msg += f" and {sheet}"
    ctx.echo(msg)


def _source_files(folder: str) -> list[Path]:
    """Every file an importer may read below ``folder`` (images and landmark files): the
    dataset's ``inputs``, so a rerun over unchanged files can skip the import."""
    from ..pipeline.importers import IMAGE_SUFFIXES

    root = Path(folder)
    if not root.is_dir():
        return []  # the importer reports the missing folder
    wanted = set(IMAGE_SUFFIXES) | {".pts", ".asf"}
    return sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in wanted)


def _import(ctx: RunContext, cfg: dict, out: Path, source, cmu_scale, force: bool) -> None:
    from ..pipeline.faces import contact_sheet
    from ..pipeline.importers import import_dataset

    kind, folder = source
    copies = int(cfg["augment"])
    config = {"prepare": _dataset_keys(cfg, augmenting=copies > 0),
              "source": {"kind": kind, "folder": str(folder),
                         "cmu_scale": "" if cmu_scale is None else cmu_scale}}
    files = _source_files(folder)
    sheet = ctx.path(SHEET)
    if not force and files and is_current(out, SCHEMA, config, files, seed=ctx.seed) and \
            (sheet.exists() or not int(cfg["contact_sheet"])):
        ctx.echo(f"prepare: {out} is current (same files, config and seed); use --force to "
                 "re-import")
        return
    ds = import_dataset(kind, folder, ctx.rng(1), size=int(cfg["image_size"]),
                        color=bool(cfg["color"]), progress=ctx.progress,
                        cmu_scale=None if cmu_scale is None else int(cmu_scale),
                        split=tuple(float(v) for v in cfg["split"]))
    extra = ""
    if copies > 0:
        from ..pipeline.augment import AugmentSettings, augment_faces

        n_real = ds.n
        ds = augment_faces(ds, copies=copies, rng=ctx.rng(3),
                           settings=AugmentSettings.from_config(cfg),
                           progress=lambda it: ctx.progress(it, total=n_real, desc="augment",
                                                            unit="face"))
        extra = f"; {n_real} real + {ds.n - n_real} augmented"
    write_dataset(out, ds, config=config, seed=ctx.seed, inputs=files)
    msg = f"prepare: imported {kind} from {folder} -> {out} ({_summary(ds)}{extra})"
    if int(cfg["contact_sheet"]) > 0:
        sheet = contact_sheet(ds, ctx.path(SHEET), n=int(cfg["contact_sheet"]))
        msg += f" and {sheet}"
    ctx.echo(msg)


@prepare.command("video")
@click.argument("output", type=click.Path(dir_okay=False))
@click.option("--schedule", default=None, metavar="T:LEVEL,...",
              help="Level keyframes, seconds:level (default [prepare] video_schedule: "
                   "neutral -> very sad -> neutral -> very happy -> neutral).")
@click.option("--fps", type=float, default=None, help="Frame rate [prepare] video_fps.")
@click.option("--width", type=int, default=None, help="Frame width [prepare] video_width.")
@click.option("--height", type=int, default=None, help="Frame height [prepare] video_height.")
@click.option("--force", is_flag=True, help="Render even if the video and its truth are current.")
@click.pass_obj
def video(ctx: RunContext, output, schedule, fps, width, height, force) -> None:
    """Render a synthetic video OUTPUT (mp4) and its per-frame truth (OUTPUT with .h5)."""
    from ..pipeline.faces import TRUTH_SCHEMA, render_video, shape_modes_path

    cfg = ctx.stage_config("prepare", {"video_schedule": schedule, "video_fps": fps,
                                       "video_width": width, "video_height": height})
    path = Path(output)
    truth = path.with_suffix(".h5")
    if path.suffix.lower() == ".h5":
        raise ConfigError(f"{path}: OUTPUT names the video (e.g. .mp4); its truth is written "
                          "beside it as .h5")
    if truth.is_file():  # never replace another stage's artefact (e.g. OUTPUT dataset.mp4)
        try:
            found = read_header(truth)["schema"]
        except ArtefactError as exc:
            found = str(exc)
        if found != TRUTH_SCHEMA:
            raise InputError(f"{truth}: the truth file of {path.name} would replace it, but it "
                             f"is not a video truth ({found}); choose another OUTPUT name")
    cfg = {k: v for k, v in cfg.items() if not k.startswith("augment")}  # real-face keys only
    config = {"prepare": cfg}
    shipped = [shape_modes_path()]
    if not force and path.is_file() and is_current(truth, TRUTH_SCHEMA, config, shipped,
                                                   seed=ctx.seed):
        ctx.echo(f"prepare video: {path} is current (same config and seed); use --force to rebuild")
        return
    res = render_video(path, cfg, ctx.rng(2), truth_path=truth, seed=ctx.seed,
                       progress=ctx.progress, inputs=shipped)
    ctx.echo(f"prepare video: wrote {res['video']} ({res['n_frames']} frames at {res['fps']:g} fps, "
             f"levels {res['level'].min():.1f}..{res['level'].max():.1f}) and truth {res['truth']}")
