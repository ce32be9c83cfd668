"""``emoreact trajectory build | export``: HOAP-3 gesture library verified by inverse dynamics.

``trajectories.h5`` (schema ``emoreact.trajectories`` v1) holds, for every level of the grid:
``traj/<level:.3f>/{t, q, qd, qdd, tau}`` and, per level row, ``levels``, ``kind``, ``duration``,
``nominal_duration``, ``retimed``, ``ok``, ``n_samples``, ``peak_torque``, ``rms_torque``,
``peak_velocity``, ``margins/{position, velocity, torque_peak, torque_rms}`` (L, nv); the limits
(``limits/*``), the gestures' via points (``plans/<kind>/{s, q}``) and the demonstrations
(``demo/<kind>/{t, tags, filtered, q_human, q_robot, head}``, plus ``truth``/``q_truth`` for the
synthetic teacher).
"""

from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from ..pipeline.artefacts import input_record, is_current, write_artefact
from ..pipeline.config import resource_path
from ..pipeline.errors import ConfigError, InputError
from ._context import RunContext

_ARTEFACT = "trajectories.h5"
# figures every build with plots writes (the demonstrations are always a happy and a sad one)
_PLOTS = ("trajectory_right_arm.png", "trajectory_left_arm.png", "trajectory_stick.png",
          "trajectory_demo_happy.png", "trajectory_demo_sad.png")


def _hoap3():
    from ..pipeline import hoap3  # heavy (pinocchio): imported when a subcommand runs

    return hoap3


@click.group("trajectory")
def trajectory() -> None:
    """HOAP-3 gesture trajectories from teacher demonstrations, verified by inverse dynamics."""


@trajectory.command("build")
@click.option("--output", "output_path", type=click.Path(dir_okay=False), default=None,
              help=f"Artefact to write (default <out>/{_ARTEFACT}).")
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
    cfg = ctx.stage_config("trajectory", {
        "happy_csv": happy_csv, "sad_csv": sad_csv, "level_step": level_step, "rate_hz": rate_hz,
        "retime": retime, "torque_scale": torque_scale, "velocity_scale": velocity_scale,
        "null_space_gain": null_space_gain})
    out = Path(output_path) if output_path else ctx.path(_ARTEFACT)
    inputs = [p for p in (cfg["happy_csv"], cfg["sad_csv"], cfg["urdf"]) if p]
    for p in inputs:
        if not Path(p).is_file():
            raise InputError(f"{p}: file does not exist")
    if not cfg["urdf"]:  # the packaged model is an input too: editing it must trigger a rebuild
        inputs.append(str(resource_path(*h.ROBOT_URDF)))
    full = {"trajectory": cfg}
    plotted = no_plots or all((out.parent / "plots" / p).is_file() for p in _PLOTS)
    if not force and plotted and is_current(out, h.SCHEMA, full, inputs, ctx.seed):
        ctx.echo(f"{out}: up to date (use --force to rebuild)")
        return
    model, limits = h.robot_and_limits(cfg)
    demos = h.demonstrations(cfg, ctx.rng(6))
    plans, inter = {}, {}
    for kind, demo in demos.items():
        plans[kind], inter[kind] = h.plan_from_demonstration(demo, model, limits, cfg)
    levels = h.level_grid(cfg)
    trajs = h.build_trajectories(model, limits, plans, cfg, levels,
                                 progress=lambda it: ctx.progress(it, total=len(levels),
                                                                  desc="levels", unit="level"))
    arrays, units = h.library_arrays(trajs, limits, plans)
    for kind, demo in demos.items():
        d = f"demo/{kind}"
        arrays.update({f"{d}/t": demo.t, f"{d}/tags": demo.tags, f"{d}/head": demo.head,
                       f"{d}/filtered": inter[kind]["filtered"],
                       f"{d}/q_human": inter[kind]["q_human"],
                       f"{d}/q_robot": inter[kind]["q_robot"]})
        units.update({f"{d}/t": "s", f"{d}/tags": "m", f"{d}/filtered": "m", f"{d}/head": "rad",
                      f"{d}/q_human": "rad", f"{d}/q_robot": "rad"})
        if demo.truth is not None:
            arrays[f"{d}/truth"], units[f"{d}/truth"] = demo.truth, "m"
            arrays[f"{d}/q_truth"], units[f"{d}/q_truth"] = demo.q_truth, "rad"
    retimed = [t for t in trajs if abs(t.duration - t.nominal_duration) > 1e-12]
    attrs = {"rate_hz": float(cfg["rate_hz"]), "n_levels": len(trajs),
             "demo_source": {k: d.source for k, d in demos.items()},
             "plan_meta": {k: p.meta for k, p in plans.items()},
             "retimed_levels": [round(t.level, 6) for t in retimed],
             "robot": str(model.name)}
    write_artefact(out, h.SCHEMA, arrays, attrs=attrs, units=units, config=full, seed=ctx.seed,
                   inputs=[input_record(p) for p in inputs])
    if not no_plots:
        _plots(h, ctx, out.parent, model, limits, trajs, demos, inter, plans, cfg)
    # the tightest joint relative to its own rating (arm 3 N m and head 1.12 N m differ)
    rel = np.stack([t.report.margins["torque_peak"] / limits.torque_peak for t in trajs])
    i, j = np.unravel_index(np.argmin(rel), rel.shape)
    worst = trajs[i]
    msg = (f"wrote {out}: {len(trajs)} levels, all within limits; tightest peak torque "
           f"{worst.report.peak_torque[j]:.3f} of {limits.torque_peak[j]:.2f} N m "
           f"({limits.names[j]}, {worst.kind} level {worst.level:g})")
    if retimed:
        r = max(retimed, key=lambda t: t.duration - t.nominal_duration)
        msg += (f"; retimed {len(retimed)} level(s), e.g. level {r.level:g} "
                f"{r.nominal_duration:.2f} s -> {r.duration:.2f} s")
    ctx.echo(msg)


def _plots(h, ctx, folder: Path, model, limits, trajs, demos, inter, plans, cfg) -> None:
    from ..pipeline.hoap3 import _plots as P

    plots = folder / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    by = {}
    for t in trajs:
        by.setdefault(t.kind, []).append(t)

    def nearest(kind, level):
        cand = by.get(kind, [])
        return min(cand, key=lambda t: abs(t.level - level)) if cand else None

    shown = [t for t in (nearest("happy", float(cfg["plot_level_happy"])),
                         nearest("sad", float(cfg["plot_level_sad"]))) if t is not None]
    names = limits.names
    P.plot_arm_joints(shown, names, "right", plots / "trajectory_right_arm.png")  # seed Fig. 11
    P.plot_arm_joints(shown, names, "left", plots / "trajectory_left_arm.png")    # seed Fig. 12
    fastest = min((t for t in trajs if t.kind != "rest"), key=lambda t: t.duration, default=None)
    if fastest is not None:
        P.plot_torques(fastest, names, limits, "left", plots / "trajectory_torques_left.png")
    ex_s = float(cfg["plot_exaggerated_s"])
    if "happy" in plans and ex_s > 0:  # seed Fig. 13 shows "an exaggerated motion"
        ex = plans["happy"].sample(ex_s, float(cfg["rate_hz"]), level=5.0)
        rep = h.verify_trajectory(model, limits, ex)
        P.plot_torques(ex, names, limits, "left", plots / "trajectory_torques_exaggerated.png",
                       note=" (exaggerated" + ("" if rep.ok else ": fails the checks") + ")")
    P.plot_stick(model, shown, plots / "trajectory_stick.png")
    for kind, demo in demos.items():
        P.plot_demo(demo.t, demo.tags, inter[kind]["filtered"], demo.truth, kind,
                    plots / f"trajectory_demo_{kind}.png")


@trajectory.command("export")
@click.option("--level", type=float, required=True, help="Emotion level in [1, 5].")
@click.option("--format", "fmt", type=click.Choice(["csv", "ros"]), default="csv",
              help="csv: one row per sample; ros: trajectory_msgs/JointTrajectory YAML/JSON.")
@click.option("--input", "input_path", type=click.Path(dir_okay=False), default=None,
              help=f"Trajectory library (default <out>/{_ARTEFACT}).")
@click.option("--output", "output_path", type=click.Path(dir_okay=False), default=None,
              help="File to write (default <out>/trajectory_L<level>.csv or .yaml; a .json "
                   "name gives JSON for --format ros).")
@click.option("--exact/--nearest", default=False,
              help="Rebuild exactly at --level (re-verified) instead of the nearest stored level.")
@click.pass_obj
def export(ctx: RunContext, level, fmt, input_path, output_path, exact) -> None:
    """Write one level's trajectory as CSV or as a ROS JointTrajectory message."""
    h = _hoap3()
    if not math.isfinite(level) or not 1.0 <= level <= 5.0:
        raise ConfigError(f"--level must be in [1, 5], got {level}")
    lib = h.load_library(Path(input_path) if input_path else ctx.path(_ARTEFACT))
    tr = lib.at_level(level) if exact else lib.stored(level)
    ext = ".csv" if fmt == "csv" else ".yaml"
    out = Path(output_path) if output_path else ctx.path(f"trajectory_L{tr.level:.2f}{ext}")
    if fmt == "csv":
        if out.suffix.lower() != ".csv":
            raise ConfigError(f"{out}: --format csv needs a .csv file name")
        h.export_csv(tr, lib.joint_names, out)
    else:
        h.export_ros(tr, lib.joint_names, out)
    ctx.echo(f"wrote {out}: {tr.kind} at level {tr.level:g}, {tr.duration:.2f} s, "
             f"{len(tr.t)} points")
