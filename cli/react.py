"""``emoreact react VIDEO``: read the face's emotion frame by frame and plan both robots.

Writes ``<out>/react/<video-stem>/``: ``annotated.mp4``, ``level.png``, ``frames.csv`` and, last,
``reaction.h5`` (so a run that stops early never leaves a result that looks complete).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import click
import numpy as np

from ..pipeline.artefacts import input_record, is_current, read_artefact, write_artefact
from ..pipeline.errors import ArtefactError, ConfigError, InputError
from ._context import RunContext

SCHEMA = "emoreact.reaction"
TRUTH_SCHEMA = "emoreact.video_truth"



def _truth_beside(video: Path, n: int) -> np.ndarray | None:
    """The per-frame true level of a synthetic video (``<stem>.h5`` beside it), if present."""
    p = video.with_suffix(".h5")
    if video.is_dir() or not p.is_file():
        return None
    try:
        art = read_artefact(p, TRUTH_SCHEMA, None, names=["level"])
    except ArtefactError:
        return None
    lv = np.asarray(art["level"], dtype=np.float64)
    return lv[:n] if lv.shape[0] >= n else None


@click.command("react")
@click.argument("video", type=click.Path(path_type=Path))
@click.option("--aam", "aam_path", type=click.Path(dir_okay=False), default=None,
              help="AAM artefact (default: <out>/aam.h5 if built from real faces, else the "
                   "shipped real-face model).")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Emotion network (default <out>/model.h5, else the shipped one).")
@click.option("--trajectories", "traj_path", type=click.Path(dir_okay=False), default=None,
              help="HOAP-3 gesture library (default <out>/trajectories.h5, else the shipped one).")
@click.option("--fk", "fk_path", type=click.Path(dir_okay=False), default=None,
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
def react(ctx: RunContext, video: Path, aam_path, model_path, traj_path, fk_path, smoothing,
          folder_fps, max_frames, neutral_band, baseline_frames, max_novelty, no_video,
          force) -> None:
    """React to VIDEO (any video OpenCV decodes, or a folder of frames).

    \b
    Per frame: Haar face detection, AAM tracking, features, the network's level; the level is
    smoothed; the HOAP-3 gesture (kind and speed from the level) is planned and verified, and the
    XIN-REN servo series imitates the face. Writes <out>/react/<stem>/.
    """
    cfg = ctx.stage_config("react", {"smoothing": smoothing, "folder_fps": folder_fps,
                                     "max_frames": max_frames,
                                     "neutral_band": list(neutral_band) if neutral_band else None,
                                     "baseline_frames": baseline_frames,
                                     "max_novelty": max_novelty,
                                     "annotate": False if no_video else None})
    if int(cfg["max_frames"]) < 0:
        raise ConfigError(f"--max-frames must be >= 0, got {cfg['max_frames']}")
    if int(cfg["baseline_frames"]) < 0:
        raise ConfigError(f"[react] baseline_frames / --baseline-frames must be >= 0, got "
                          f"{cfg['baseline_frames']}")
    mx = float(cfg.get("max_novelty", 0.0))
    if not (math.isfinite(mx) and mx >= 0):
        raise ConfigError(f"[react] max_novelty / --max-novelty must be >= 0 (0 = off), got {mx}")
    if not (math.isfinite(float(cfg["onset_s"])) and float(cfg["onset_s"]) >= 0):
        raise ConfigError(f"[react] onset_s must be >= 0 seconds, got {cfg['onset_s']}")
    nb = list(cfg["neutral_band"])
    if nb and not (len(nb) == 2 and 1.0 <= float(nb[0]) <= float(nb[1]) <= 5.0):
        raise ConfigError(f"[react] neutral_band / --neutral-band must be [low, high] with "
                          f"1 <= low <= high <= 5, got {nb}")
    from ..pipeline import react as R
    from ..pipeline.models import resolve_model

    info = R.probe_video(video, float(cfg["folder_fps"]))  # bad video: one line, before any work
    resolved = {k: resolve_model(k, out=ctx.path(), given=g) for k, g in
                (("aam", aam_path), ("model", model_path), ("trajectories", traj_path),
                 ("fk", fk_path))}
    paths = {k: r.path for k, r in resolved.items()}
    stem = info.path.name if info.kind == "folder" else info.path.stem
    folder = ctx.path("react", stem)
    out_h5 = folder / "reaction.h5"
    inputs = ([info.path] if info.kind == "video" else []) + list(paths.values())
    xcfg = _xinren_config(ctx, paths["fk"])
    full_cfg = {"react": cfg, "xinren": xcfg}  # both shape the result: a change in either redoes it
    if (not force and info.kind == "video"
            and is_current(out_h5, SCHEMA, full_cfg, inputs, ctx.seed)):
        ctx.echo(f"{out_h5}: up to date (use --force to redo)")
        return

    from ..pipeline import aam as A
    from ..pipeline import hoap3 as H
    from ..pipeline import xinren as X
    from ..pipeline.emotion import load_emotion_model

    aam = A.load_aam(paths["aam"])
    net = load_emotion_model(paths["model"])
    net.check_layout(list(A.FEATURE_NAMES))
    library = H.load_library(paths["trajectories"])
    robot = H.load_robot(library.cfg.get("urdf") or None, float(library.cfg["armature"]))
    fk = X.load_fk(paths["fk"])

    limit = int(cfg["max_frames"]) or None
    n_expected = min(info.n_frames, limit) if limit else info.n_frames
    tracker = R.GuardedTracker(aam, {k: cfg[k] for k in R.TRACK_KEYS})
    lost = tracker.lost_residual
    frames = ctx.progress(R.iter_frames(info.path, float(cfg["folder_fps"]), limit),
                          total=n_expected, desc=f"react {stem}", unit="frame")
    per = R.perceive(frames, tracker, net, lost_residual=lost, features_fn=A.shape_features,
                     baseline_frames=int(cfg["baseline_frames"]), max_novelty=mx)
    fps = info.fps
    n = per.n_frames
    t_plan = time.perf_counter()
    # untrusted readings (inputs out of the training range) are "no reading" for the level
    smoothed = R.smooth_level(per.gated_level, fps, cfg)
    law, cache, tcfg = R.gesture_law(library, robot, cfg["neutral_band"] or None)
    band = tuple(float(b) for b in tcfg["neutral_band"])
    onset = max(1, int(round(float(cfg["onset_s"]) * fps)))
    sched = R.schedule_reactions(smoothed, per.face_found, fps, law, trusted=per.trusted,
                                 onset_frames=onset)
    hoap = R.plan_hoap3(sched, cache, library, robot)
    xin = R.imitate_face(per.landmarks, per.face_found, smoothed, fk,
                         band=band,
                         xcfg=xcfg, fps=fps, rng=ctx.rng(7),
                         min_neutral=int(cfg["neutral_min_frames"]))
    plan_seconds = time.perf_counter() - t_plan
    truth = _truth_beside(info.path, n)

    # Only now, with every model loaded and the whole video read, is the old result retired: a run
    # that fails earlier leaves it intact, and it never sits beside half-new outputs.
    out_h5.unlink(missing_ok=True)
    folder.mkdir(parents=True, exist_ok=True)
    if cfg["annotate"]:
        _write_video(ctx, R, info, folder / "annotated.mp4", per, smoothed, sched, hoap, xin,
                     band, robot, limit)
    R.plot_level(folder / "level.png", per.time, per.raw_level, smoothed, sched, band,
                 truth=truth, title=f"{info.path.name}: emotion level and HOAP-3 gestures")
    R.write_frames_csv(folder / "frames.csv", R.frame_columns(per, smoothed, sched, hoap, xin))
    arrays, units, attrs = R.reaction_arrays(per, smoothed, sched, hoap, xin)
    attrs.update({"video": str(info.path), "video_kind": info.kind, "fps": fps, "n_frames": n,
                  "width": info.width, "height": info.height, "neutral_band": list(band),
                  "lost_residual": lost, "perception_seconds": per.seconds,
                  "perception_fps": n / per.seconds if per.seconds > 0 else math.nan,
                  "plan_seconds": plan_seconds,
                  # identity normalisation: the rule of the model and the person's neutral used
                  "subject_baseline": net.baseline,
                  "baseline_frames": int(cfg["baseline_frames"]),
                  "baseline_rows": per.baseline_rows,
                  "baseline": ({} if per.baseline is None else
                               {k: float(v) for k, v in zip(per.feature_names, per.baseline)}),
                  "models": {k: str(p) for k, p in paths.items()},
                  "model_origins": {k: r.origin for k, r in resolved.items()}})
    if truth is not None:
        attrs["truth_mae_smoothed"] = float(np.nanmean(np.abs(smoothed - truth)))
    write_artefact(out_h5, SCHEMA, arrays, attrs=attrs, units=units, config=full_cfg,
                   seed=ctx.seed, inputs=[input_record(p) for p in inputs])
    found = int(per.face_found.sum())
    kinds = [g.kind for g in sched.gestures]
    msg = (f"wrote {folder}/: {n} frames, face in {found} ({100.0 * found / n:.0f} %), "
           f"trusted {100.0 * per.trusted_fraction:.0f} % of them"
           f"{'' if mx > 0 else ' (no gating)'}, "
           f"perception {n / per.seconds:.0f} frames/s; {kinds.count('sad')} sad and "
           f"{kinds.count('happy')} happy gesture(s), "
           f"{'all verified' if hoap.ok.all() else f'{int((~hoap.ok).sum())} failing verification'}"
           f"; XIN-REN G^S {xin.metrics['G_S']:.1f} G^T {xin.metrics['G_T']:.1f} "
           f"G^D {xin.metrics['G_D']:.1f} %")
    if truth is not None:
        msg += f"; MAE vs truth {attrs['truth_mae_smoothed']:.3f}"
    msg += "; models: " + ", ".join(f"{k} {r.origin}" + ("" if r.origin == "shipped" else f" ({r.path})")
                                    for k, r in resolved.items())
    ctx.echo(msg)


def _xinren_config(ctx: RunContext, fk_path: Path) -> dict:
    """The ``[xinren]`` section the FK model was fitted with (so the simulated robot face that
    plays the servos is the one the model learned), else the current one."""
    import tomllib

    from ..pipeline.artefacts import read_header

    try:
        stored = tomllib.loads(read_header(fk_path)["config"]).get("xinren")
    except (tomllib.TOMLDecodeError, ArtefactError):
        stored = None
    current = ctx.stage_config("xinren")
    return {**current, **stored} if isinstance(stored, dict) else current


def _write_video(ctx, R, info, path, per, smoothed, sched, hoap, xin, band, robot, limit) -> None:
    from ..pipeline.hoap3 import arm_joint_indices, head_joint_indices

    il, ir = arm_joint_indices(robot, "left"), arm_joint_indices(robot, "right")
    ih = head_joint_indices(robot)
    span = max(2, int(round(10.0 * info.fps)))  # the sparkline shows the last 10 s
    frames = ctx.progress(R.iter_frames(info.path, info.fps, limit), total=per.n_frames,
                          desc="annotated.mp4", unit="frame")
    with R.VideoSink(path, info.fps) as sink:
        for fr in frames:
            i = fr.index
            if i >= per.n_frames:
                break
            gi = int(sched.gesture[i])
            g = sched.gestures[gi] if gi >= 0 else None
            head = np.zeros(3)
            head[: ih.size] = hoap.q[i, ih]
            sink.write(R.annotate_frame(
                fr.image, landmarks=per.landmarks[i] if per.face_found[i] else None,
                box=per.box[i] if per.face_found[i] else None, raw=float(per.raw_level[i]),
                smoothed=float(smoothed[i]), band=band, gesture=None if g is None else g.kind,
                clock=float(sched.clock[i]) if g is not None else 0.0,
                duration=g.duration if g is not None else 0.0, hold=bool(sched.hold[i]),
                q_left=hoap.q[i, il], q_right=hoap.q[i, ir], head=head, servos=xin.servos[i],
                time_s=fr.time, verdict="" if g is None else ("ok" if hoap.ok[gi] else "LIMIT"),
                history=smoothed[max(0, i + 1 - span):i + 1],
                trusted=bool(per.trusted[i]) or not bool(per.face_found[i])))
        if sink.n_frames != per.n_frames:
            raise InputError(f"{info.path}: decoded {sink.n_frames} frames on the second pass, "
                             f"{per.n_frames} on the first")
        sink.close()
