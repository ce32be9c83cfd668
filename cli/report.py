"""``emoreact report``: the run's REPORT.md with the seeds' tables beside ours
(:func:`emoreact.pipeline.report.report_run`)."""

from __future__ import annotations

import os
from pathlib import Path

import click

from ._context import RunContext


@click.command("report")
@click.option("--started", type=float, default=None,
              help="POSIX time the run started (make reproduce passes it) for the wall time.")
@click.option("--started-file", type=click.Path(dir_okay=False), default=None,
              help="A file whose modification time is the run's start.")
@click.pass_obj
def report(ctx: RunContext, started: float | None, started_file: str | None) -> None:
    """Write <out>/reproduce/REPORT.md from the artefacts under <out> (nothing is re-run)."""
    from ..pipeline.report import report_run

    if started is None and started_file and Path(started_file).is_file():
        started = os.path.getmtime(started_file)
    result = report_run(out=ctx.out, folder=ctx.path("reproduce"), started=started)
    ctx.echo(result.summary(result.write()))
