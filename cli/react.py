"""``emoreact react VIDEO``: read the face's emotion frame by frame and plan both robots
(:func:`emoreact.pipeline.react.react_video`); writes ``<out>/react/<video-stem>/``."""

from __future__ import annotations

from pathlib import Path

import click

from ._context import RunContext


@click.command("react")
@click.argument("video", type=click.Path(path_type=Path))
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
                   "the median over the first N face frames (causal) instead of all of them "
                   "(0; [react] baseline_frames).")
@click.option("--max-novelty", type=float, default=None, metavar="Z",
              help="Do not act on a face frame whose network input has a feature more than Z "
                   "training sd out ([react] max_novelty; 0 = no gating).")
@click.option("--no-video", is_flag=True, help="Skip annotated.mp4.")
@click.option("--force", is_flag=True, help="Redo even if reaction.h5 is up to date.")
@click.pass_obj
def react(ctx: RunContext, video: Path, aam, model, trajectories, fk, smoothing, folder_fps,
          max_frames, neutral_band, baseline_frames, max_novelty, no_video, force) -> None:
    """React to VIDEO (any video OpenCV decodes, or a folder of frames).

    \b
    Per frame: Haar face detection, AAM tracking, features, the network's level; the level is
    smoothed; the HOAP-3 gesture (kind and speed from the level) is planned and verified, and the
    XIN-REN servo series imitates the face. Writes <out>/react/<stem>/.
    """
    from ..pipeline.react import ModelFiles, Reaction, ReactSettings, probe_video, \
        react_video, reaction_folder
    from ..pipeline.xinren import XinrenSettings

    settings = ctx.settings(ReactSettings, smoothing=smoothing, folder_fps=folder_fps,
                            max_frames=max_frames, neutral_band=neutral_band,
                            baseline_frames=baseline_frames, max_novelty=max_novelty,
                            annotate=False if no_video else None)
    info = probe_video(video, float(settings.folder_fps))  # a bad video: one line, before work
    files = ModelFiles.resolve(out=ctx.path(), aam=aam, model=model, trajectories=trajectories,
                               fk=fk)
    xinren, folder = ctx.settings(XinrenSettings), reaction_folder(ctx.path(), info)
    if not force and Reaction.is_current(folder, info, files=files, settings=settings,
                                         xinren=xinren, seed=ctx.seed):
        return ctx.echo(f"{folder / 'reaction.h5'}: up to date (use --force to redo)")
    reaction = react_video(info, models=files.load(xinren=xinren), settings=settings,
                           seed=ctx.seed, progress=ctx.progress)
    reaction.write(folder, progress=ctx.progress)
    ctx.echo(reaction.summary(folder))
