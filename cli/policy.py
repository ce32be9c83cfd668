"""``emoreact policy train`` — approach or avoid a person: Q-learning on seed 003's grid.

The stage itself is :func:`emoreact.pipeline.policy.train_policy` (the layout of ``policy.h5`` is
in its module); react's use of the result is :func:`emoreact.pipeline.policy.plan_base`.
"""

from __future__ import annotations

from pathlib import Path

import click

from ..pipeline.registry import ARTEFACTS
from ._context import RunContext

_ARTEFACT = ARTEFACTS["policy"]


@click.group("policy")
def policy() -> None:
    """The mobile base's approach/avoid policy (seed 003 §7.3): Q-learning vs value iteration."""


@policy.command("train")
@click.option("--output", "output_path", type=click.Path(dir_okay=False), default=None,
              help=f"Artefact to write (default <out>/{_ARTEFACT.file}).")
@click.option("--episodes", type=int, default=None,
              help="Episodes in all; train_fraction of them (0.8) train, the rest test.")
@click.option("--angle-frame", type=click.Choice(["heading", "grid", "literal"]), default=None,
              help="How the 0-7 angle code and the actions are read (see [policy] angle_frame).")
@click.option("--max-steps", type=int, default=None, help="Steps before an episode is cut.")
@click.option("--eval-every", type=int, default=None,
              help="Score the greedy policy every N training episodes (0 = at the end only).")
@click.option("--no-plots", is_flag=True, help="Skip the learning-curve figure.")
@click.option("--force", is_flag=True, help="Retrain even if the artefact is up to date.")
@click.pass_obj
def train(ctx: RunContext, output_path, episodes, angle_frame, max_steps, eval_every, no_plots,
          force) -> None:
    """Learn <out>/policy.h5 by Q-learning; compare it with the value-iteration optimum."""
    from ..pipeline import policy as p

    settings = ctx.settings(p.PolicySettings, episodes=episodes, angle_frame=angle_frame,
                            max_steps=max_steps, eval_every=eval_every)
    out = Path(output_path) if output_path else _ARTEFACT.path(ctx.out)
    if not force and p.policy_is_current(out, settings=settings, seed=ctx.seed,
                                         plots=not no_plots):
        ctx.echo(f"{out}: up to date (use --force to retrain)")
        return
    result = p.train_policy(settings=settings, rng=ctx.rng("policy.train"),
                            progress=lambda it, **kw: ctx.progress(it, unit="block", **kw))
    result.write(out, seed=ctx.seed)
    if not no_plots:
        result.plot(out.parent / "plots")
    ctx.echo(result.summary())
