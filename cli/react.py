"""``emoreact react VIDEO...``: read the face's emotion frame by frame and plan both robots
(:func:`emoreact.pipeline.react.react_batch` over :func:`~emoreact.pipeline.react.react_video`);
writes ``<out>/react/<video-stem>/`` per video, and ``<out>/react/summary.csv`` for several."""

from __future__ import annotations

from pathlib import Path

import click

from ._context import RunContext

#: ``--gestures`` given without a file: the run's own <out>/gestures.h5
_RUN_OWN = "<out>/gestures.h5"


@click.command("react")
@click.argument("videos", metavar="VIDEO...", nargs=-1, required=True,
                type=click.Path(path_type=Path))
@click.option("--aam", type=click.Path(dir_okay=False), default=None,
              help="AAM artefact (default: <out>/aam.h5 if built from real faces, else the "
                   "shipped real-face model).")
@click.option("--model", type=click.Path(dir_okay=False), default=None,
              help="Emotion network (default <out>/model.h5, else the shipped one).")
@click.option("--trajectories", type=click.Path(dir_okay=False), default=None,
              help="HOAP-3 gesture library (default <out>/trajectories.h5, else the shipped one).")
@click.option("--fk", type=click.Path(dir_okay=False), default=None,
              help="XIN-REN forward-kinematics model (default <out>/xinren_fk.h5, else the "
                   "shipped one).")
@click.option("--classifier", type=click.Path(dir_okay=False), default=None,
              help="Expression classifier (default <out>/classifier.h5 if there; none shipped: "
                   "without one, no expression classes).")
@click.option("--policy", type=click.Path(dir_okay=False), default=None,
              help="Mobile base's approach/avoid policy (default <out>/policy.h5 if there; none "
                   "shipped: without one, no base plan).")
@click.option("--gestures", "gestures", is_flag=False, flag_value=_RUN_OWN, default=None,
              type=click.Path(dir_okay=False), metavar="[FILE]",
              help="Also read the body's pose (BlazePose, ~17 ms a frame) and the gesture intent "
                   "per frame by this gestures.h5 (alone: <out>/gestures.h5); off by default. "
                   "Put it after the videos or give the file.")
@click.option("--smoothing", type=click.Choice(["kalman", "exponential", "none"]), default=None,
              help="Level filter [react] smoothing.")
@click.option("--fps", "folder_fps", type=float, default=None,
              help="Frame rate of a folder of images [react] folder_fps.")
@click.option("--max-frames", type=int, default=None, help="Read at most N frames (0 = all).")
@click.option("--neutral-band", type=float, nargs=2, default=None, metavar="LOW HIGH",
              help="No gesture while the smoothed level is inside this band "
                   "([react] neutral_band; [] there = the trajectory library's).")
@click.option("--baseline-frames", type=int, default=None, metavar="N",
              help="With a model trained with subject_baseline = median: the person's neutral is "
                   "estimated from the first N face frames (causal) instead of all of them "
                   "(0; [react] baseline_frames).")
@click.option("--baseline-estimator", type=click.Choice(["mode", "median"]), default=None,
              help="How the person's neutral is estimated from those frames: the densest point "
                   "of their features near the median (mode, default) or the median "
                   "([react] baseline_estimator).")
@click.option("--max-novelty", type=float, default=None, metavar="Z",
              help="Do not act on a face frame whose network input has a feature more than Z "
                   "training sd out ([react] max_novelty; 0 = no gating).")
@click.option("--faces", type=click.Choice(["largest", "all"]), default=None,
              help="The single largest face (default), or every face, each with a stable id and "
                   "its own level ([react] faces).")
@click.option("--person", default=None, metavar="largest|centre|ID",
              help="With --faces all, whom the robots react to: the largest face, the one "
                   "nearest the centre, or a face id ([react] person).")
@click.option("--no-video", is_flag=True, help="Skip annotated.mp4.")
@click.option("--jobs", type=int, default=1, metavar="N",
              help="Several videos: N worker processes on this machine (1 = this process).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Several videos: run them on the Dask cluster at ADDRESS (tcp://host:8786); "
                   "its workers need emoreact and these paths.")
@click.option("--rosbag", is_flag=True,
              help="Also write each video's ROS 2 bag (MCAP) to <out>/react/<stem>/reaction_bag/.")
@click.option("--force", is_flag=True, help="Redo even if reaction.h5 is up to date.")
@click.pass_obj
def react(ctx: RunContext, videos: tuple[Path, ...], aam, model, trajectories, fk, classifier,
          policy, gestures, smoothing,
          folder_fps, max_frames, neutral_band, baseline_frames, baseline_estimator, max_novelty,
          faces, person, no_video, jobs,
          scheduler, rosbag, force) -> None:
    """React to each VIDEO (any video OpenCV decodes, a folder of frames, or a folder of videos).

    \b
    Per frame: Haar face detection, AAM tracking, features, the network's level; the level is
    smoothed; the HOAP-3 gesture (kind and speed from the level) is planned and verified, and the
    XIN-REN servo series imitates the face; with a classifier, the expression class per face
    frame; with a policy, the mobile base's plan; with --gestures, the body's pose and gesture
    intent per frame (and the base's plan heeds a wave or a stop). Writes <out>/react/<stem>/
    per video; with several, <out>/react/summary.csv (exit 1 if any failed). Up-to-date videos
    are skipped.
    """
    from ..pipeline.errors import EmoreactError
    from ..pipeline.react import ModelFiles, ReactSettings, react_batch
    from ..pipeline.xinren import XinrenSettings

    settings = ctx.settings(ReactSettings, smoothing=smoothing, folder_fps=folder_fps,
                            max_frames=max_frames, neutral_band=neutral_band,
                            baseline_frames=baseline_frames,
                            baseline_estimator=baseline_estimator, max_novelty=max_novelty,
                            faces=faces, person=person, annotate=False if no_video else None)
    files = ModelFiles.resolve(out=ctx.path(), aam=aam, model=model, trajectories=trajectories,
                               fk=fk, classifier=classifier, policy=policy,
                               gestures=True if gestures == _RUN_OWN else gestures)
    plan = None
    if files.policy is not None:  # the base's plan reads [policy] neutral_band and plan_*
        from ..pipeline.policy import PolicySettings

        plan = ctx.settings(PolicySettings)
    batch = react_batch(videos, models=files, settings=settings,
                        xinren=ctx.settings(XinrenSettings), seed=ctx.seed, out=ctx.path(),
                        jobs=jobs, scheduler=scheduler, force=force, rosbag=rosbag,
                        progress=ctx.progress, policy=plan)
    if batch.single:  # one video named: its line (written or up to date), or its one error
        row = batch.rows[0]
        if row.status == "failed":
            raise row.exception or EmoreactError(row.error)
        return ctx.echo(row.message)
    ctx.echo(batch.summary(batch.write(ctx.path())))
    for row in batch.failed:
        click.echo(f"emoreact: error: {row.error}", err=True)
    if batch.failed:
        raise click.exceptions.Exit(1)
