"""``emoreact train``: the emotion-level network from ``features.h5`` (seed 000 §3, §6 A)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import click
import numpy as np

from ..pipeline.artefacts import input_record, is_current
from ..pipeline.config import dumps_toml
from ..pipeline.emotion import (
    ACTIVATIONS,
    METHODS,
    MODEL_SCHEMA,
    load_features,
    save_emotion_model,
    settings_from_config,
    train_emotion,
)
from ..pipeline.errors import ConfigError
from ._context import RunContext


def _model_name(method: str) -> str:
    return "model.h5" if method == "de" else f"model_{method}.h5"


@click.command("train")
@click.option("--method", type=click.Choice(METHODS), default=None,
              help="Trainer (default [train] method = de). Writes <out>/model.h5 for de and "
                   "<out>/model_<method>.h5 for backprop and hybrid.")
@click.option("--features", "features_path", type=click.Path(dir_okay=False), default=None,
              help="Input features artefact (default <out>/features.h5).")
@click.option("--output", "output_path", type=click.Path(dir_okay=False), default=None,
              help="Model artefact to write (default by method, see --method).")
@click.option("--layers", type=int, default=None, help="Hidden layers, 1..4.")
@click.option("--units", type=int, default=None, help="Units per hidden layer.")
@click.option("--activation", type=click.Choice(ACTIVATIONS), default=None,
              help="Hidden activation (threshold: DE only).")
@click.option("--subject-baseline", type=click.Choice(["none", "median"]), default=None,
              help="Identity normalisation [train] subject_baseline: 'median' reads every face "
                   "relative to its person's median features.")
@click.option("--population", type=int, default=None, help="DE population NP (>= 3).")
@click.option("--generations", type=int, default=None, help="DE maximum generations.")
@click.option("--F", "de_F", type=float, default=None, help="DE differential weight F.")
@click.option("--CR", "de_CR", type=float, default=None, help="DE crossover probability.")
@click.option("--optimizer", type=click.Choice(["sgd", "adam"]), default=None,
              help="Backprop optimiser.")
@click.option("--lr", type=float, default=None, help="Backprop learning rate η.")
@click.option("--momentum", type=float, default=None, help="Backprop (sgd) momentum.")
@click.option("--batch", type=int, default=None, help="Backprop mini-batch (0 = full batch).")
@click.option("--epochs", type=int, default=None, help="Backprop maximum epochs.")
@click.option("--loss", type=click.Choice(["l1", "l2"]), default=None,
              help="Training loss of the chosen method (de_loss / bp_loss; hybrid: both).")
@click.option("--time-budget", type=float, default=None, help="Stop training after SECONDS.")
@click.option("--sweep", type=click.Choice(["table1", "table2", "compare"]), default=None,
              help="Reproduce seed Table 1 (backprop), Table 2 (DE; also Fig. 19), or compare "
                   "the methods at defaults and equal wall-clock; writes <out>/train_sweep/.")
@click.option("--full", is_flag=True, help="Sweep with [train] sweep_full_seeds seeds per cell.")
@click.option("--seeds", type=int, default=None, help="Sweep seeds per cell (overrides config).")
@click.option("--force", is_flag=True, help="Retrain even if the model is up to date.")
@click.pass_obj
def train(ctx: RunContext, method, features_path, output_path, layers, units, activation,
          subject_baseline, population, generations, de_F, de_CR, optimizer, lr, momentum, batch, epochs,
          loss, time_budget, sweep, full, seeds, force) -> None:
    """Train the emotion-level network (1 very sad .. 5 very happy) on <out>/features.h5.

    \b
    Default: DE/rand/1/bin (seed Equ. 15) -> <out>/model.h5.
    --method backprop -> <out>/model_backprop.h5, --method hybrid -> <out>/model_hybrid.h5.
    Metrics are on the held-out (test-split) subjects.
    """
    overrides = {"method": method, "layers": layers, "units": units, "activation": activation,
                 "subject_baseline": subject_baseline, "de_population": population, "de_generations": generations, "de_F": de_F,
                 "de_CR": de_CR, "bp_optimizer": optimizer, "bp_lr": lr, "bp_momentum": momentum,
                 "bp_batch": batch, "bp_epochs": epochs, "time_budget": time_budget}
    if loss is not None:
        chosen = method or ctx.stage_config("train")["method"]
        if chosen in ("de", "hybrid"):
            overrides["de_loss"] = loss
        if chosen in ("backprop", "hybrid"):
            overrides["bp_loss"] = loss
    cfg = ctx.stage_config("train", overrides)
    settings = settings_from_config(cfg)  # validates every option before any work
    features = Path(features_path) if features_path else ctx.path("features.h5")
    if sweep is not None:
        _sweep(ctx, cfg, features, sweep, full, seeds, force)
        return
    if full or seeds is not None:
        raise ConfigError("--full and --seeds only apply with --sweep")
    out = Path(output_path) if output_path else ctx.path(_model_name(settings.method))
    if not force and is_current(out, MODEL_SCHEMA, {"train": cfg}, [features], ctx.seed):
        ctx.echo(f"{out}: up to date (use --force to retrain)")
        return
    splits = load_features(features)
    if splits.n("val") == 0:
        ctx.warn(f"{features}: no usable validation rows; training without early stopping")
    bar = None
    if ctx.show_progress:
        from tqdm import tqdm

        total = (settings.de.generations if settings.method != "backprop" else 0) + \
            (settings.bp.epochs if settings.method != "de" else 0)
        bar = tqdm(total=total, desc=f"train {settings.method}", leave=False, dynamic_ncols=True)

    def cb(phase: str, step: int, loss: float, val: float) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{phase} loss {loss:.3f} val {val:.3f}")

    model = train_emotion(splits, settings, ctx.rng(4), callback=cb)
    if bar is not None:
        bar.close()
    save_emotion_model(out, model, config={"train": cfg}, seed=ctx.seed, inputs=[features])
    t = model.metrics["test"]
    info = model.metrics["info"]
    if t.get("n", 0):
        ctx.echo(f"{out}: {settings.method} {'-'.join(map(str, model.arch.sizes))} "
                 f"{model.arch.activation}, subject baseline {model.baseline}, "
                 f"{info['train_seconds']:.1f} s; held-out "
                 f"{t['n']} faces / {t.get('subjects', 0)} subjects: MAE {t['mae']:.3f}, "
                 f"success {t['success']:.1f} %, 3-class {t['accuracy3']:.1f} %")
    else:
        ctx.echo(f"{out}: {settings.method} trained in {info['train_seconds']:.1f} s "
                 f"(no test rows: no held-out metrics)")


def _sweep(ctx: RunContext, cfg: dict, features: Path, sweep: str, full: bool,
           seeds: int | None, force: bool) -> None:
    from ..pipeline.emotion._sweep import (
        build_cells,
        csv_table,
        markdown_table,
        plot_convergence,
        run_cells,
        runs_csv,
        summarise,
    )

    n_seeds = int(seeds if seeds is not None else
                  cfg["sweep_full_seeds"] if full else cfg["sweep_seeds"])
    if n_seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {n_seeds}")
    out_dir = ctx.path("train_sweep")
    stamp = {"features_sha256": input_record(features)["sha256"] if features.is_file() else "",
             "config": dumps_toml({"train": cfg}), "seed": ctx.seed, "seeds": n_seeds}
    done = out_dir / f"{sweep}.json"
    if not force and done.is_file() and features.is_file():
        try:
            old = json.loads(done.read_text(encoding="utf-8")).get("stamp")
        except (OSError, ValueError):
            old = None
        if old == stamp and all((out_dir / f"{sweep}.{e}").is_file() for e in ("csv", "md")):
            ctx.echo(f"{out_dir}: {sweep} up to date (use --force to rerun)")
            return
    splits = load_features(features)
    if splits.n("test") == 0:
        raise ConfigError(f"{features}: no test rows, a sweep has nothing to measure on")
    workers = int(cfg["sweep_workers"])
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = ctx.rng(4, {"table1": 1, "table2": 2, "compare": 3}[sweep])
    t0 = time.perf_counter()

    def progress(it, total):
        return ctx.progress(it, total=total, desc=f"sweep {sweep}", unit="run")

    cells = build_cells(sweep, cfg)
    results = run_cells(splits, cells, n_seeds, rng, workers=workers, progress=progress)
    if sweep == "compare":
        rows = summarise(cells, results)
        med = {r["key"][0]: float(np.median([x["seconds"] for x in results
                                             if x["cell"] == i])) for i, r in enumerate(rows)}
        extra = build_cells(sweep, cfg, equal_time={"bp": med["backprop"], "de": med["de"]})[3:]
        results2 = run_cells(splits, extra, n_seeds, ctx.rng(4, 3, 1), workers=workers,
                             progress=progress)
        for r in results2:
            r["cell"] += len(cells)
        cells, results = cells + extra, results + results2
    rows = summarise(cells, results)
    (out_dir / f"{sweep}.csv").write_text(csv_table(sweep, rows), encoding="utf-8")
    md = markdown_table(sweep, rows)
    (out_dir / f"{sweep}.md").write_text(md, encoding="utf-8")
    (out_dir / f"{sweep}_runs.csv").write_text(runs_csv(sweep, cells, results), encoding="utf-8")
    written = [f"{sweep}.csv", f"{sweep}.md", f"{sweep}_runs.csv"]
    if sweep == "table2":
        plot_convergence(cells, results, out_dir / "fig19_de_convergence.png")
        written.append("fig19_de_convergence.png")
    # Written last: its stamp marks the sweep complete (a rerun with the same inputs skips it).
    tmp = out_dir / f"{sweep}.json.partial"
    tmp.write_text(json.dumps(
        {"sweep": sweep, "seeds": n_seeds, "features": str(features), "stamp": stamp,
         "n_train": splits.n("train"), "n_val": splits.n("val"), "n_test": splits.n("test"),
         "rows": [{k: (list(v) if isinstance(v, tuple) else v) for k, v in r.items()}
                  for r in rows]}, indent=1), encoding="utf-8")
    tmp.replace(out_dir / f"{sweep}.json")
    best = max(rows, key=lambda r: r["success_mean"])
    ctx.echo(f"{out_dir}: {', '.join(written)} ({len(cells)} cells x {n_seeds} seeds, "
             f"{time.perf_counter() - t0:.0f} s); best {best['label']}: success "
             f"{best['success_mean']:.1f} ± {best['success_std']:.1f} %, MAE "
             f"{best['mae_mean']:.3f}")
