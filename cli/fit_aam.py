"""``emoreact fit-aam``: build an Active Appearance Model from the training split of
``dataset.h5`` (``aam.h5`` + a PNG of its modes) and fit it to every image (``features.h5`` + an
overlay PNG of fits on test faces): :func:`emoreact.pipeline.aam.build_and_fit`.

    emoreact fit-aam                                   # <out>/dataset.h5 -> <out>/aam.h5, features.h5
    emoreact fit-aam --model aam.h5 --data other/dataset.h5   # fit other data, no rebuild
"""

from __future__ import annotations

import click

from ..pipeline.aam import FEATURES, FitAAMPaths, FitAAMSettings, build_and_fit
from ..pipeline.errors import ConfigError
from ._context import RunContext


def _scales(text: str | None) -> list[float] | None:
    try:
        return None if text is None else [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"--scales: expected numbers like 0.5,1.0, got {text!r}") from None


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
    settings = ctx.settings(FitAAMSettings, algorithm=algorithm, scales=_scales(scales),
                            features=appearance)
    paths = FitAAMPaths.resolve(ctx.out, data=data_path, model=model_path, features=features_path)
    dataset = paths.read_dataset()
    model = paths.reusable_model(settings, seed=ctx.seed, force=force)  # None: build one
    if model is not None and not force and paths.features_current(settings, seed=ctx.seed):
        ctx.echo(f"fit-aam: {paths.features} is current (same data, model, config); "
                 "use --force to refit")
        return
    result = build_and_fit(dataset=dataset, settings=settings, model=model,
                           rng_build=ctx.rng("fit_aam.build"), rng_figure=ctx.rng("fit_aam.figure"),
                           progress=ctx.progress,
                           log=None if ctx.quiet else lambda m: click.echo(f"  {m}", err=True))
    result.write(paths.aam, paths.features, seed=ctx.seed, inputs=[paths.data])
    ctx.echo(result.summary())
    for warning in result.warnings():
        ctx.warn(warning)


fit_aam = fit_aam_cmd
