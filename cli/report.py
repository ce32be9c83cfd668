"""``emoreact report``: the run's REPORT.md with the seeds' tables beside ours."""

from __future__ import annotations

import os
import time
from pathlib import Path

import click

from ..pipeline.report import build_report
from ._context import RunContext


@click.command("report")
@click.option("--started", type=float, default=None,
              help="POSIX time the run started (make reproduce passes it) for the wall time.")
@click.option("--started-file", type=click.Path(dir_okay=False), default=None,
              help="A file whose modification time is the run's start.")
@click.pass_obj
def report(ctx: RunContext, started: float | None, started_file: str | None) -> None:
    """Write <out>/reproduce/REPORT.md from the artefacts under <out> (nothing is re-run)."""
    if started is None and started_file and Path(started_file).is_file():
        started = os.path.getmtime(started_file)
    folder = ctx.path("reproduce")
    folder.mkdir(parents=True, exist_ok=True)
    text = build_report(ctx.out, folder, started=started)
    target = folder / "REPORT.md"
    partial = target.with_name(target.name + ".partial")
    partial.write_text(text, encoding="utf-8")
    os.replace(partial, target)
    ctx.echo(f"report: wrote {target} ({len(text.splitlines())} lines, "
             f"{time.strftime('%H:%M:%S')})")
