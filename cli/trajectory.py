"""``emoreact trajectory build | export``: HOAP-3 gesture library verified by inverse dynamics.

The stage itself is :func:`emoreact.pipeline.hoap3.build_trajectory_library` (the layout of
``trajectories.h5`` is in its module); export is :func:`emoreact.pipeline.hoap3.export_trajectory`.
"""

from __future__ import annotations

from pathlib import Path

import click

from ..pipeline.registry import ARTEFACTS
from ._context import RunContext

_ARTEFACT = ARTEFACTS["trajectories"]


def _hoap3():
    from ..pipeline import hoap3  # heavy (pinocchio): imported when a subcommand runs

    return hoap3


@click.group("trajectory")
def trajectory() -> None:
    """HOAP-3 gesture trajectories from teacher demonstrations, verified by inverse dynamics."""


@trajectory.command("build")
@click.option("--output", "output_path", type=click.Path(dir_okay=False), default=None,
              help=f"Artefact to write (default <out>/{_ARTEFACT.file}).")
@click.option("--happy-csv", type=click.Path(dir_okay=False), default=None,
              help="Tag recording (CSV) for the happy demonstration instead of the synthetic one.")
@click.option("--sad-csv", type=click.Path(dir_okay=False), default=None,
              help="Tag recording (CSV) for the sad demonstration.")
@click.option("--level-step", type=float, default=None, help="Level grid step (default 0.1).")
@click.option("--rate", "rate_hz", type=float, default=None, help="Sample rate, Hz (default 200).")
@click.option("--retime/--no-retime", default=None,
              help="On a limit violation slow the gesture down to the fastest passing duration "
                   "(default: fail with the violation).")
@click.option("--torque-scale", type=float, default=None,
              help="Multiply the torque ratings (e.g. 0.2 to see the failure path).")
@click.option("--velocity-scale", type=float, default=None,
              help="Multiply the (estimated 4.76 rad/s) velocity limit, e.g. 0.6 to see retiming.")
@click.option("--null-space-gain", type=float, default=None, help="k_l of Equ. 22 (0 disables).")
@click.option("--no-plots", is_flag=True, help="Skip the PNG figures.")
@click.option("--force", is_flag=True, help="Rebuild even if the artefact is up to date.")
@click.pass_obj
def build(ctx: RunContext, output_path, happy_csv, sad_csv, level_step, rate_hz, retime,
          torque_scale, velocity_scale, null_space_gain, no_plots, force) -> None:
    """Build <out>/trajectories.h5: verified trajectories for levels 1.0 ... 5.0, and plots."""
    h = _hoap3()
    settings = ctx.settings(h.TrajectorySettings, happy_csv=happy_csv, sad_csv=sad_csv,
                            level_step=level_step, rate_hz=rate_hz, retime=retime,
                            torque_scale=torque_scale, velocity_scale=velocity_scale,
                            null_space_gain=null_space_gain)
    out = Path(output_path) if output_path else _ARTEFACT.path(ctx.out)
    if not force and h.library_is_current(out, settings=settings, seed=ctx.seed,
                                          plots=not no_plots):
        ctx.echo(f"{out}: up to date (use --force to rebuild)")
        return
    lib = h.build_trajectory_library(
        settings=settings, rng=ctx.rng("trajectory.demonstrations"),
        progress=lambda levels: ctx.progress(levels, desc="levels", unit="level"))
    lib.write(out, seed=ctx.seed)
    if not no_plots:
        lib.plot(out.parent / "plots")
    ctx.echo(f"wrote {out}: {lib.summary()}")


@trajectory.command("export")
@click.option("--level", type=float, required=True, help="Emotion level in [1, 5].")
# the choices are hoap3.EXPORT_FORMATS, spelled out so that --help does not import pinocchio
@click.option("--format", "fmt", type=click.Choice(["csv", "ros", "rosbag"]), default="csv",
              help="csv: one row per sample; ros: trajectory_msgs/JointTrajectory YAML/JSON; "
                   "rosbag: a ROS 2 bag folder (MCAP) with the JointTrajectory on "
                   "/hoap3/joint_trajectory.")
@click.option("--input", "input_path", type=click.Path(dir_okay=False), default=None,
              help=f"Trajectory library (default <out>/{_ARTEFACT.file}).")
@click.option("--output", "output_path", type=click.Path(), default=None,
              help="File to write (default <out>/trajectory_L<level>.csv or .yaml; a .json "
                   "name gives JSON for --format ros), or the bag folder for --format rosbag "
                   "(default <out>/trajectory_L<level>_bag).")
@click.option("--exact/--nearest", default=False,
              help="Rebuild exactly at --level (re-verified) instead of the nearest stored level.")
@click.pass_obj
def export(ctx: RunContext, level, fmt, input_path, output_path, exact) -> None:
    """Write one level's trajectory as CSV or as a ROS JointTrajectory message."""
    h = _hoap3()
    source = Path(input_path) if input_path else _ARTEFACT.path(ctx.out)
    exported = h.export_trajectory(source, level=level, fmt=fmt, exact=exact)
    out = exported.write(Path(output_path) if output_path else ctx.path(exported.file_name))
    ctx.echo(f"wrote {out}: {exported.summary()}")
