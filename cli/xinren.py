"""``emoreact xinren collect | fit-fk | imitate`` — the XIN-REN face robot on its simulator."""

from __future__ import annotations

import json
import time
from pathlib import Path

import click
import numpy as np

from ..pipeline.artefacts import is_current, read_artefact, write_artefact
from ..pipeline.errors import ArtefactError, ConfigError, InputError
from ..pipeline.xinren import (FK_KINDS, FK_SCHEMA, IMITATION_SCHEMA, SAMPLES_SCHEMA, FKModel,
                               SimulatorParams, collect_samples, evaluate_fk, evaluate_imitation,
                               fit_fk, fit_jaeckel, fk_report, imitation_report)
from ._context import RunContext

_STREAM = 5  # issue number: keeps this stage's random streams apart from the others'


def _report_dir(ctx: RunContext) -> Path:
    return ctx.path("xinren")


def _finite(arr: np.ndarray, what: str, path: Path) -> np.ndarray:
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{path}: {what} contains NaN or inf")
    return arr


@click.group("xinren")
def xinren() -> None:
    """XIN-REN face robot: collect samples, fit the FK model, imitate a performer."""


@xinren.command("collect")
@click.option("--samples", type=int, default=None, help="Random servo vectors (default 15000).")
@click.option("--force", is_flag=True, help="Redo even if the artefact is current.")
@click.pass_obj
def collect(ctx: RunContext, samples: int | None, force: bool) -> None:
    """Algorithm 1: random servo vectors on the simulator -> xinren_samples.h5."""
    cfg = ctx.stage_config("xinren", {"samples": samples})
    if int(cfg["samples"]) < 1:
        raise ConfigError(f"--samples must be >= 1, got {cfg['samples']}")
    out = ctx.path("xinren_samples.h5")
    if not force and is_current(out, SAMPLES_SCHEMA, {"xinren": cfg}, seed=ctx.seed):
        ctx.echo(f"{out}: up to date")
        return
    params = SimulatorParams.from_config(cfg["simulator"])
    t0 = time.perf_counter()
    smp = collect_samples(params, ctx.rng(_STREAM, 1), int(cfg["samples"]), int(cfg["rest_frames"]),
                          float(cfg["collect_fps"]), progress=ctx.progress)
    write_artefact(
        out, SAMPLES_SCHEMA,
        {"servo": smp["servo"].astype(np.float32), "effective": smp["effective"].astype(np.float32),
         "shape": smp["shape"].astype(np.float32), "raw": smp["raw"].astype(np.float32),
         "true": smp["true"].astype(np.float32), "s0": smp["s0"], "c0": smp["c0"]},
        attrs={"simulator": params.as_dict(), "collect_fps": float(cfg["collect_fps"]),
               "n_samples": int(cfg["samples"])},
        units={"servo": "counts", "effective": "counts", "shape": "px", "raw": "px",
               "true": "px", "s0": "px", "c0": "counts"},
        config={"xinren": cfg}, seed=ctx.seed)
    ctx.echo(f"{out}: {len(smp['servo'])} samples in {time.perf_counter() - t0:.1f} s")


def _read_samples(path: Path) -> tuple[dict, dict]:
    art = read_artefact(path, SAMPLES_SCHEMA)
    arr = {k: np.asarray(art[k], dtype=float) for k in ("servo", "shape", "s0", "c0")}
    for k, v in arr.items():
        _finite(v, k, path)
    if arr["servo"].ndim != 2 or arr["servo"].shape[1] != 7 or \
            arr["shape"].shape != (len(arr["servo"]), 48, 2):
        raise ArtefactError(f"{path}: servo/shape arrays have inconsistent shapes")
    return arr, art.attrs


@xinren.command("fit-fk")
@click.option("--samples-file", type=click.Path(dir_okay=False), default=None,
              help="xinren_samples.h5 (default under --out).")
@click.option("--partitions", type=int, default=None, help="Random partitions (default 10).")
@click.option("--n-train", type=int, default=None, help="Training samples per partition.")
@click.option("--n-test", type=int, default=None, help="Test samples per partition.")
@click.option("--force", is_flag=True, help="Refit even if the artefact is current.")
@click.pass_obj
def fit_fk_cmd(ctx: RunContext, samples_file: str | None, partitions: int | None,
               n_train: int | None, n_test: int | None, force: bool) -> None:
    """Energy FK (Eq. 7-8) and comparators; Tables II-IV, Fig. 4 -> xinren_fk.h5."""
    cfg = ctx.stage_config("xinren", {"partitions": partitions, "n_train": n_train,
                                      "n_test": n_test})
    src = Path(samples_file) if samples_file else ctx.path("xinren_samples.h5")
    out = ctx.path("xinren_fk.h5")
    # the figure is the report's last file: with it present, the whole report was written
    if not force and (_report_dir(ctx) / "fig4_point_deviation.png").is_file() and \
            is_current(out, FK_SCHEMA, {"xinren": cfg}, [src], seed=ctx.seed):
        ctx.echo(f"{out}: up to date (use --force to refit)")
        return
    smp, attrs = _read_samples(src)
    c, s, s0, c0 = smp["servo"], smp["shape"], smp["s0"], smp["c0"]
    rng = ctx.rng(_STREAM, 2)
    t0 = time.perf_counter()
    res = evaluate_fk(c, s, s0, c0, rng, int(cfg["partitions"]), int(cfg["n_train"]),
                      int(cfg["n_test"]), cfg, progress=ctx.progress)
    arrays: dict[str, np.ndarray] = {}
    fit_secs = {}
    for kind in FK_KINDS:
        t1 = time.perf_counter()
        model = fit_fk(kind, c, s, s0, c0, rng=rng, cfg=cfg)
        fit_secs[kind] = time.perf_counter() - t1
        arrays.update(model.to_arrays(f"models/{kind}"))
    arrays["models/energy/A_paper"] = FKModel("energy", s0, c0,
                                              {"A": arrays["models/energy/A"]}).A_paper
    arrays["jaeckel/W"] = fit_jaeckel(c, s, s0)
    for k in ("shape_dev", "position_dev", "x_dev", "y_dev", "fit_seconds", "partitions"):
        arrays[f"evaluation/{k}"] = res[k]
    arrays["evaluation/kinds"] = res["kinds"]
    write_artefact(out, FK_SCHEMA, arrays,
                   attrs={"simulator": attrs.get("simulator", {}),
                          "table2": res["table2"], "table3": res["table3"],
                          "table4": res["table4"], "final_fit_seconds": fit_secs},
                   units={"models/energy/A_paper": "px^2 per count^2",
                          "evaluation/shape_dev": "px", "evaluation/position_dev": "px",
                          "evaluation/x_dev": "px", "evaluation/y_dev": "px",
                          "evaluation/fit_seconds": "s"},
                   config={"xinren": cfg}, seed=ctx.seed, inputs=[src])
    paths = fk_report(res, _report_dir(ctx))
    e = next(r for r in res["table2"] if r["kind"] == "energy")
    ctx.echo(f"{out}: energy FK shape {e['shape_mean']:.2f} px, position "
             f"{e['position_mean']:.2f} px over {cfg['partitions']} partitions "
             f"({time.perf_counter() - t0:.1f} s); tables in {paths[0].parent}")


def _features_performer(path: Path) -> list[dict]:
    art = read_artefact(path, "emoreact.features")
    lm = np.asarray(art["landmarks"], dtype=float)
    if lm.ndim != 3 or lm.shape[1:] != (68, 2):
        raise InputError(f"{path}: landmarks must be (n, 68, 2) for retargeting, got {lm.shape}")
    ok = np.all(np.isfinite(lm), axis=(1, 2))
    if "detected" in art:
        ok &= np.asarray(art["detected"], dtype=bool)
    lm = lm[ok]
    if len(lm) < 3:
        raise InputError(f"{path}: fewer than 3 usable 68-point frames")
    return [{"category": "features", "landmarks68": lm, "neutral68": lm[0]}]


@xinren.command("imitate")
@click.option("--fk-file", type=click.Path(dir_okay=False), default=None,
              help="xinren_fk.h5 (default under --out).")
@click.option("--g", "g", type=float, default=None, help="Weighting factor g of Eq. (14).")
@click.option("--solver", type=click.Choice(["gn", "lbfgsb", "penalty"]), default=None,
              help="IK solver for the proposed method.")
@click.option("--performer-series", type=int, default=None, help="Performer series (default 20).")
@click.option("--test-moments", type=int, default=None, help="Random T1 test moments (500).")
@click.option("--landmarks", "landmarks_file", type=click.Path(dir_okay=False), default=None,
              help="Use the 68-point landmarks of a features.h5 as the performer sequence.")
@click.option("--force", is_flag=True, help="Redo even if the artefact is current.")
@click.pass_obj
def imitate_cmd(ctx: RunContext, fk_file: str | None, g: float | None, solver: str | None,
                performer_series: int | None, test_moments: int | None,
                landmarks_file: str | None, force: bool) -> None:
    """IK imitation: Fig. 5-8, the g sweep and Table V -> xinren_imitation.h5."""
    cfg = ctx.stage_config("xinren", {"g": g, "solver": solver,
                                      "performer_series": performer_series,
                                      "test_moments": test_moments})
    src = Path(fk_file) if fk_file else ctx.path("xinren_fk.h5")
    out = ctx.path("xinren_imitation.h5")
    wanted = [src] + ([Path(landmarks_file)] if landmarks_file else [])
    if not force and (_report_dir(ctx) / "fig8_methods.png").is_file() and \
            is_current(out, IMITATION_SCHEMA, {"xinren": cfg}, wanted, seed=ctx.seed):
        ctx.echo(f"{out}: up to date (use --force to redo)")
        return
    art = read_artefact(src, FK_SCHEMA)
    models: dict = {k: FKModel.from_arrays(art.arrays, k, where=str(src))
                    for k in ("energy", "cubic", "bp")}
    if "jaeckel/W" not in art:
        raise ArtefactError(f"{src}: has no Jaeckel inverse map 'jaeckel/W'")
    models["jaeckel"] = _finite(np.asarray(art["jaeckel/W"], dtype=float), "jaeckel/W", src)
    sim_cfg = art.attrs.get("simulator") or cfg["simulator"]
    params = SimulatorParams.from_config(sim_cfg)
    inputs = [src]
    performer = None
    if landmarks_file:
        performer = _features_performer(Path(landmarks_file))
        inputs.append(Path(landmarks_file))
    t0 = time.perf_counter()
    ev = evaluate_imitation(models, params, ctx.rng(_STREAM, 3), cfg, progress=ctx.progress,
                            performer=performer)
    arrays = {k: v for k, v in ev.items() if isinstance(v, np.ndarray)}
    write_artefact(out, IMITATION_SCHEMA, arrays,
                   attrs={"table5": ev["table5"], "solver_rows": ev["solver_rows"],
                          "g": float(cfg["g"]), "solver": cfg["solver"]},
                   units={"performer_targets": "px", "t1_targets": "px",
                          "t1_servo_true": "counts", "performer_servos_proposed": "counts",
                          "t1_rmse_c_sweep": "fraction of 255",
                          "t1_rmse_c_methods": "fraction of 255",
                          "performer_indicators_sweep": "percent",
                          "performer_indicators_methods": "percent"},
                   config={"xinren": cfg}, seed=ctx.seed, inputs=inputs)
    paths = imitation_report(ev, _report_dir(ctx))
    ours = next(r for r in ev["table5"] if r["key"] == "proposed")
    ctx.echo(f"{out}: proposed G^S {ours['space_similarity']:.1f}, G^T "
             f"{ours['time_similarity']:.1f}, G^D {ours['movement_smoothness']:.1f} "
             f"({json.dumps(round(ours['frames_per_s']))} frames/s; "
             f"{time.perf_counter() - t0:.1f} s); tables in {paths[0].parent}")
