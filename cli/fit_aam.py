"""``emoreact fit-aam``: build an Active Appearance Model from the training split of
``dataset.h5`` (``aam.h5`` + a PNG of its modes) and fit it to every image (``features.h5`` + an
overlay PNG of fits on test faces).

    emoreact fit-aam                                   # <out>/dataset.h5 -> <out>/aam.h5, features.h5
    emoreact fit-aam --model aam.h5 --data other/dataset.h5   # fit other data, no rebuild
"""

from __future__ import annotations

import time
from pathlib import Path

import click
import numpy as np

from ..pipeline.aam import (BUILD_DEFAULTS, FEATURES, SCHEMA, build_aam, detect_faces,
                            init_shape_from_box, load_aam, nme, save_aam, shape_features)
from ..pipeline.aam import fit_aam as _fit_one
from ..pipeline.aam._figures import model_figure, overlay_figure
from ..pipeline.artefacts import input_record, is_current, write_artefact
from ..pipeline.dataset import read_dataset
from ..pipeline.errors import ConfigError, InputError
from ._context import RunContext

FEATURES_SCHEMA = "emoreact.features"
AAM_FILE = "aam.h5"
FEATURES_FILE = "features.h5"
MODEL_PNG = "aam_model.png"
OVERLAY_PNG = "aam_fits.png"
FIT_KEYS = ("algorithm", "overlay_faces")


def _algorithm_names(algorithm: str) -> list[str] | None:
    """The algorithm names of ``--algorithm`` (None for the measured plan), checked before any
    work so that a typo never rebuilds or replaces an artefact."""
    if algorithm in ("", "auto"):
        return None
    names = [a.strip() for a in algorithm.split(",")]
    from ..pipeline.aam import ALGORITHMS

    bad = [a for a in names if a not in ALGORITHMS]
    if bad:
        raise ConfigError(f"--algorithm: unknown {bad} (known: auto, {', '.join(ALGORITHMS)})")
    return names


def _plan_override(model, algorithm: str, cfg: dict) -> list[dict] | None:
    names = _algorithm_names(algorithm)
    if names is None:
        return None
    if len(names) == 1:
        names = names * len(model.scales)
    if len(names) != len(model.scales):
        raise ConfigError(f"--algorithm: give one algorithm or one per scale ({len(model.scales)}), "
                          f"got {algorithm!r}")
    if any("sdm" in a for a in names) and "sdm_r" not in model.scales[-1].tables:
        raise ConfigError("--algorithm: this model has no regression cascade (sdm)")
    iters = {"poic": cfg["poic_iterations"], "aic": cfg["aic_iterations"],
             "sdm": cfg["sdm_stages"], "sdm+poic": cfg["poic_iterations"]}
    return [{"algorithm": a, "iterations": int(iters[a])} for a in names]


@click.command("fit-aam")
@click.option("--data", "data_path", type=click.Path(dir_okay=False), default=None,
              help="dataset.h5 to fit (default <out>/dataset.h5).")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Fit with this aam.h5 instead of building one from the data's train split.")
@click.option("--features", "features_path", type=click.Path(dir_okay=False), default=None,
              help="Where to write features.h5 (default beside the data set).")
@click.option("--algorithm", default=None,
              help="[fit_aam] algorithm: auto (the plan measured at build time), or poic, aic, "
                   "sdm, sdm+poic — one for all scales or comma-separated per scale.")
@click.option("--scales", default=None, help="[fit_aam] scales, e.g. 0.5,1.0 (coarse to fine).")
@click.option("--appearance", "appearance", type=click.Choice(list(FEATURES)), default=None,
              help="[fit_aam] features: the dense feature image the texture is read from "
                   "(hog fits real faces best; see configs/real_faces.toml).")
@click.option("--force", is_flag=True, help="Rebuild and refit even if the outputs are current.")
@click.pass_obj
def fit_aam_cmd(ctx: RunContext, data_path, model_path, features_path, algorithm, scales,
                appearance, force) -> None:
    """Build an AAM from dataset.h5's train split and fit it to every face."""
    over = {"algorithm": algorithm, "features": appearance}
    if scales is not None:
        try:
            over["scales"] = [float(v) for v in scales.split(",")]
        except ValueError:
            raise ConfigError(f"--scales: expected numbers like 0.5,1.0, got {scales!r}") from None
    cfg = ctx.stage_config("fit_aam", over)
    _algorithm_names(str(cfg["algorithm"]))
    data = Path(data_path) if data_path else ctx.path("dataset.h5")
    if not data.is_file():
        raise InputError(f"{data}: no such data set (run 'emoreact prepare' first, or give --data)")
    ds = read_dataset(data)
    out_dir = data.parent if data_path else ctx.path()
    feats_out = Path(features_path) if features_path else out_dir / FEATURES_FILE

    build_cfg = {k: cfg[k] for k in BUILD_DEFAULTS if k in cfg}
    if model_path:
        aam_path = Path(model_path)
        model = load_aam(aam_path)
    else:
        aam_path = ctx.path(AAM_FILE)
        config = {"fit_aam": build_cfg}
        if not force and is_current(aam_path, SCHEMA, config, inputs=[data], seed=ctx.seed):
            model = load_aam(aam_path)
        else:
            model = _build(ctx, ds, data, aam_path, build_cfg)
    if ds.has_landmarks.any() and model.n_points != ds.n_points:
        raise InputError(f"{data}: {ds.n_points}-point landmarks, but {aam_path} has "
                         f"{model.n_points} points")
    plan = _plan_override(model, str(cfg["algorithm"]), cfg)
    fit_cfg = {"fit_aam": {**build_cfg, **{k: cfg[k] for k in FIT_KEYS}}}
    inputs = [data, aam_path]
    if not force and is_current(feats_out, FEATURES_SCHEMA, fit_cfg, inputs=inputs, seed=ctx.seed):
        ctx.echo(f"fit-aam: {feats_out} is current (same data, model, config); use --force to refit")
        return
    _fit_all(ctx, ds, model, plan, cfg, fit_cfg, inputs, feats_out, out_dir)


def _build(ctx: RunContext, ds, data: Path, aam_path: Path, build_cfg: dict):
    train = ds.indices("train")
    train = train[ds.has_landmarks[train]]
    if train.size < 3:
        raise InputError(f"{data}: needs at least 3 landmarked training faces to build an AAM, "
                         f"found {train.size}")
    val = ds.indices("val")
    # the plan and the quality threshold are measured on the validation faces as they are, not
    # on augmented copies of them (prepare --augment)
    from ..pipeline.augment import augmented_rows

    val = val[ds.has_landmarks[val] & ~augmented_rows(ds.names[val])]
    model = build_aam(ds.images[train], ds.landmarks[train], build_cfg, ctx.rng(3),
                      val_images=ds.images[val] if val.size else None,
                      val_landmarks=ds.landmarks[val] if val.size else None,
                      progress=lambda it: ctx.progress(it, desc="aam build"),
                      log=(lambda m: None) if ctx.quiet else (lambda m: click.echo(f"  {m}", err=True)))
    model.meta["markup"] = ds.markup
    model.meta["source"] = ds.source    # react takes a run's AAM by default only if not synthetic
    save_aam(aam_path, model, config={"fit_aam": build_cfg}, seed=ctx.seed, inputs=[data])
    model_figure(model, aam_path.with_name(MODEL_PNG), ctx.rng(4))
    return model


def _fit_all(ctx, ds, model, plan, cfg, fit_cfg, inputs, feats_out: Path, out_dir: Path) -> None:
    n, P = ds.n, model.n_points
    ks, kc = model.n_shape, model.n_appearance
    lm = np.full((n, P, 2), np.nan, np.float32)
    b_s = np.full((n, ks), np.nan, np.float32)
    c = np.full((n, kc), np.nan, np.float32)
    residual = np.full(n, np.nan, np.float32)
    converged = np.zeros(n, bool)
    detected = np.zeros(n, bool)
    iterations = np.zeros(n, np.int32)
    time_ms = np.full(n, np.nan, np.float32)
    det_ms = np.full(n, np.nan, np.float32)
    boxes = np.full((n, 4), np.nan, np.float32)
    det = model.meta.get("detector", {})
    for i in ctx.progress(range(n), desc="aam fit", total=n):
        img = ds.images[i]
        t0 = time.perf_counter()
        found = detect_faces(img, **det)
        det_ms[i] = (time.perf_counter() - t0) * 1e3
        if len(found) == 0:
            continue
        detected[i] = True
        boxes[i] = found[0]
        r = _fit_one(model, img, init_shape_from_box(model, found[0]), plan=plan)
        lm[i], b_s[i], c[i] = r.landmarks, r.b_s, r.c
        residual[i], converged[i], iterations[i], time_ms[i] = (r.residual, r.converged,
                                                                r.iterations, r.time_ms)
    if P == 68:
        features, names = shape_features(lm)
    else:  # no spline layout for other markups: the aligned shape is the descriptor
        features = _aligned(model, lm).reshape(n, -1)
        names = [f"{a}{j}" for j in range(P) for a in ("x", "y")]
    aligned = _aligned(model, lm)
    arrays = {
        "landmarks": lm, "b_s": b_s, "c": c, "features": features.astype(np.float32),
        "aligned": aligned.astype(np.float32), "residual": residual, "converged": converged,
        "detected": detected, "iterations": iterations, "time_ms": time_ms,
        "detect_ms": det_ms, "box": boxes,
        "level": ds.level, "label": ds.label, "subject": ds.subject, "split": ds.split,
    }
    errs = np.full(n, np.nan)
    ok = detected & ds.has_landmarks
    if ok.any() and ds.n_points == P:
        errs[ok] = nme(lm[ok], ds.landmarks[ok])
    arrays["nme"] = errs.astype(np.float32)
    write_artefact(feats_out, FEATURES_SCHEMA, arrays,
                   attrs={"feature_names": names, "markup": ds.markup,
                          "plan": plan or model.plan, "n_points": P},
                   units={"landmarks": "px", "time_ms": "ms", "detect_ms": "ms", "box": "px",
                          "aligned": "unit-norm model frame"},
                   config=fit_cfg, seed=ctx.seed, inputs=inputs)
    test = ds.indices("test")
    show = test if test.size else np.arange(n)
    show = show[: int(cfg["overlay_faces"])]
    titles = [f"{'ok' if converged[i] else ('fail' if detected[i] else 'no face')} "
              f"{'' if np.isnan(errs[i]) else f'{errs[i]:.3f}'}" for i in show]
    ref = ds.landmarks[show] if ds.has_landmarks.any() and ds.n_points == P else None
    if ref is not None:
        ref = np.where(ds.has_landmarks[show][:, None, None], ref, np.nan)
    overlay_figure(ds.images[show], lm[show], ref,
                   titles, feats_out.with_name(OVERLAY_PNG))
    te = np.isin(np.arange(n), test) & np.isfinite(errs)
    msg = (f"fit-aam: {n} faces, {detected.sum()} detected, {converged.sum()} converged, "
           f"{np.nanmedian(time_ms) if detected.any() else float('nan'):.2f} ms/fit (median)")
    if te.any():
        msg += f"; test NME mean {np.nanmean(errs[te]):.4f} median {np.nanmedian(errs[te]):.4f}"
    ctx.echo(msg + f" -> {feats_out}")
    if not detected.all():
        ctx.warn(f"no face found in {(~detected).sum()} of {n} images (rows flagged detected=False)")


def _aligned(model, lm: np.ndarray) -> np.ndarray:
    out = np.full(lm.shape, np.nan)
    ok = np.isfinite(lm).all(axis=(1, 2))
    if ok.any():
        from ..pipeline.aam import align_similarity, apply_similarity

        mean = np.broadcast_to(model.mean_shape, lm[ok].shape)
        A, t = align_similarity(lm[ok], mean)
        out[ok] = apply_similarity(A, t, lm[ok].astype(np.float64))
    return out


fit_aam = fit_aam_cmd
