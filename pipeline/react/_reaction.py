"""The react stage: :func:`react_video` reads a video and plans both robots; the
:class:`Reaction` it returns writes ``annotated.mp4``, ``level.png``, ``frames.csv`` and, last,
``reaction.h5``."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..artefacts import input_record, is_current, write_artefact
from ..errors import ArtefactError, ConfigError, EmoreactWarning, InputError
from ..registry import ARTEFACTS
from ..streams import stream
from ..threads import stage_threads
from ._draw import VideoSink, annotate_frame
from ._expression import Expression, ExpressionCrops, base_plan
from ._gestures import BodyIntent, BodyPose
from ._frames import DecodeReport, VideoInfo, check_playable, io_depth, iter_frames, probe_video
from ._models import ReactionModels
from ._outputs import plot_level, write_frames_csv
from ._record import frame_columns, reaction_arrays
from ._run import HoapPlan, Perception, gesture_law, perceive, plan_hoap3
from ._schedule import ReactionSchedule, schedule_reactions
from ._settings import ReactSettings
from ._smooth import smooth_level
from ._track import GuardedTracker
from ._xinren import XinrenPlan, imitate_face

__all__ = ["Reaction", "check_gestures", "react_video", "reaction_folder"]

Progress = Callable[..., Iterable]  # (iterable, *, total, desc, unit) -> iterable, like tqdm


def reaction_folder(out: str | Path, info: VideoInfo) -> Path:
    """``<out>/react/<stem>/``: a video's stem, or a folder of frames' name."""
    stem = info.path.name if info.kind == "folder" else info.path.stem
    return Path(out) / "react" / stem


def _truth_beside(video: Path, n: int) -> np.ndarray | None:
    """The per-frame true level of a synthetic video (``<stem>.h5`` beside it), if present."""
    p = video.with_suffix(".h5")
    if video.is_dir() or not p.is_file():
        return None
    from ..faces import read_truth_levels

    try:
        lv = read_truth_levels(p)
    except ArtefactError as exc:
        # the truth only adds the MAE: the reaction goes on, but a damaged truth is said aloud
        warnings.warn(f"{exc}; no MAE against the truth", EmoreactWarning, stacklevel=2)
        return None
    return lv[:n] if lv.shape[0] >= n else None


def _config(settings: ReactSettings, xinren, policy=None, gestures: bool = False
            ) -> dict[str, Any]:
    """The config ``reaction.h5`` stores: both sections shape the result, so a change in either
    redoes it (``xinren``: the FK model's fitted settings, see ModelFiles.xinren_settings); with a
    policy, also the ``[policy]`` keys the base's plan reads (``PLAN_KEYS``); with ``--gestures``,
    a ``react_gestures`` table naming the pose model (the option's state: a reaction made without
    it is not current for a run with it, nor the reverse; without it the config is as before)."""
    cfg = {"react": settings.as_config(), "xinren": xinren.as_config()}
    if policy is not None:
        from ..policy import PLAN_KEYS

        cfg["policy"] = {k: v for k, v in policy.as_config().items() if k in PLAN_KEYS}
    if gestures:
        from ..gestures import shipped_pose_model

        cfg["react_gestures"] = {"pose_model": shipped_pose_model().name}
    return cfg


def check_gestures(settings: ReactSettings, gestures: bool) -> None:
    """The body reading follows one person from the first frame, whom ``faces = "all"`` only
    picks after the whole video: refuse the pair (one line) before any work.

    Raises
    ------
    ConfigError
    """
    if gestures and settings.faces == "all":
        raise ConfigError('--gestures reads one person\'s body from the first frame: use it with '
                          '[react] faces = "largest" (not --faces all)')


def _plan_settings(used: bool, policy):
    """The ``[policy]`` settings the base's plan uses: ``policy`` (default ``PolicySettings()``)
    when a policy is ``used``, else None (no plan, nothing stored)."""
    if not used:
        return None
    if policy is None:
        from ..policy import PolicySettings

        policy = PolicySettings()
    return policy


def _inputs(info: VideoInfo, files) -> list[Path]:
    """The files ``reaction.h5`` is made from (a folder of frames is not hashed)."""
    return ([info.path] if info.kind == "video" else []) + files.paths


@dataclass
class Reaction:
    """One video's reaction: what was seen, and what both robots do.

    Attributes
    ----------
    info : VideoInfo
    settings : ReactSettings
    models : ReactionModels
    seed : int
    perception : Perception
        Per-frame landmarks, fit quality, features, raw level, trust.
    smoothed : ndarray, shape (n_frames,)
        The smoothed level of the trusted readings.
    schedule : ReactionSchedule
        HOAP-3 gestures over the frames.
    hoap : HoapPlan
        The verified joint plan and torques per frame.
    xinren : XinrenPlan
        The XIN-REN servo series and its similarity indicators.
    band : (float, float)
        The neutral band used.
    truth : ndarray, shape (n_frames,), or None
        A synthetic video's true level (from the artefact beside it).
    plan_seconds : float
    decode : DecodeReport or None
        Frames decoded against those the file declares (``truncated``: a cut or damaged file).
    faces : FaceSet or None
        ``faces = "all"``: every face's record and the person chosen (``perception`` is that
        person's); None for the single largest face.
    expression : Expression or None
        With a classifier: the expression class probabilities of every face frame (the
        person's, and each face's with ``faces = "all"``); None without one.
    base : BasePlan or None
        With a policy: the mobile base's per-frame plan (:func:`plan_base`); None without one.
    policy_settings : PolicySettings or None
        The ``[policy]`` settings the base's plan used (None without a policy).
    body : BodyIntent or None
        With ``--gestures``: the person's pose per frame and their gesture intent per frame (from
        the first full window; none on a clip shorter than a window or without a pose); None
        without.
    """

    info: VideoInfo
    settings: ReactSettings
    models: ReactionModels
    seed: int
    perception: Perception
    smoothed: np.ndarray
    schedule: ReactionSchedule
    hoap: HoapPlan
    xinren: XinrenPlan
    band: tuple[float, float]
    truth: np.ndarray | None
    plan_seconds: float
    decode: DecodeReport | None = None
    faces: Any = None  # FaceSet with faces = "all" (perception is then its person's)
    expression: Expression | None = None
    base: Any = None  # BasePlan with a policy
    policy_settings: Any = None
    body: BodyIntent | None = None

    @property
    def n_frames(self) -> int:
        return self.perception.n_frames

    @property
    def action_names(self) -> tuple[str, ...]:
        """The names of the base policy's 8 actions (its ``angle_frame``'s reading); () without
        a policy."""
        if self.base is None:
            return ()
        from ..policy import ACTION_NAMES

        return tuple(ACTION_NAMES[self.models.policy.settings.angle_frame])

    @property
    def truth_mae(self) -> float | None:
        """MAE of the smoothed level against a synthetic video's truth (None without one)."""
        if self.truth is None:
            return None
        return float(np.nanmean(np.abs(self.smoothed - self.truth)))

    @staticmethod
    def is_current(folder: str | Path, info: VideoInfo, *, models: ReactionModels | None = None,
                   files=None, settings: ReactSettings, xinren=None, seed: int,
                   policy=None) -> bool:
        """Whether ``folder/reaction.h5`` was made from this video, these model files (a
        classifier or policy among them), settings and seed (a folder of frames is never taken
        as current: its files are not hashed).

        Pass the loaded ``models``, or their ``files`` and the run's ``xinren`` settings (so the
        check needs no model loaded); ``policy``: the run's ``[policy]`` settings (used only
        when the files include a policy).
        """
        if info.kind != "video":
            return False
        if models is not None:
            files, xcfg = models.files, models.xinren
        else:
            xcfg = files.xinren_settings(xinren)
        return is_current(Path(folder) / ARTEFACTS["reaction"].file, ARTEFACTS["reaction"],
                          _config(settings, xcfg, _plan_settings(files.policy is not None, policy),
                                  gestures=files.gestures is not None),
                          _inputs(info, files), seed)

    # -- writing ---------------------------------------------------------------------------------
    def write(self, folder: str | Path, *, progress: Progress | None = None) -> Path:
        """Write ``annotated.mp4`` (if ``settings.annotate``), ``level.png``, ``frames.csv`` and,
        last, ``reaction.h5`` into ``folder``; returns the ``reaction.h5`` path.

        The old ``reaction.h5`` is removed first: a write that fails leaves no result that looks
        complete beside half-new outputs.
        """
        folder = Path(folder)
        out_h5 = folder / ARTEFACTS["reaction"].file
        out_h5.unlink(missing_ok=True)
        folder.mkdir(parents=True, exist_ok=True)
        per, info = self.perception, self.info
        if self.settings.annotate:
            self._write_video(folder / "annotated.mp4", progress)
        plot_level(folder / "level.png", per.time, per.raw_level, self.smoothed, self.schedule,
                   self.band, truth=self.truth,
                   title=f"{info.path.name}: emotion level and HOAP-3 gestures")
        columns = frame_columns(per, self.smoothed, self.schedule, self.hoap, self.xinren,
                                expression=self.expression, base=self.base,
                                action_names=self.action_names, body=self.body)
        if self.faces is not None:
            from ._faces import face_arrays, face_rows

            columns = {"frame": columns.pop("frame"), "face_id": self.faces.face_id(), **columns}
            write_frames_csv(folder / "faces.csv", face_rows(self.faces))
        write_frames_csv(folder / "frames.csv", columns)
        arrays, units, attrs = reaction_arrays(per, self.smoothed, self.schedule, self.hoap,
                                               self.xinren, expression=self.expression,
                                               base=self.base, action_names=self.action_names,
                                               body=self.body)
        if self.base is not None:
            attrs["base_angle_frame"] = str(self.models.policy.settings.angle_frame)
        if self.faces is not None:
            face_arrays(self.faces, arrays, units, attrs)
            if self.expression is not None:  # every face's classes, as faces/* (K, n, C)
                arrays["faces/expression_probabilities"] = np.stack(
                    [self.expression.faces.get(k, np.full_like(self.expression.probabilities,
                                                               np.nan))
                     for k in self.faces.ids])
        n, net = self.n_frames, self.models.emotion
        attrs.update({"video": str(info.path), "video_kind": info.kind, "fps": info.fps,
                      "n_frames": n, "width": info.width, "height": info.height,
                      "neutral_band": list(self.band),
                      "lost_residual": float(self.settings.lost_residual),
                      "max_residual_ratio": float(per.max_residual_ratio),
                      "residual_median": float(per.residual_median),
                      "max_residual_z": float(per.max_residual_z),
                      "residual_spread": float(per.residual_spread),
                      "perception_seconds": per.seconds,
                      "perception_fps": n / per.seconds if per.seconds > 0 else math.nan,
                      "plan_seconds": self.plan_seconds,
                      # identity normalisation: the rule of the model and the person's neutral used
                      "subject_baseline": net.baseline,
                      "baseline_frames": int(self.settings.baseline_frames),
                      "baseline_estimator": (self.settings.baseline_estimator
                                             if per.baseline is not None else "none"),
                      "baseline_rows": per.baseline_rows,
                      "baseline": ({} if per.baseline is None else
                                   {k: float(v) for k, v in zip(per.feature_names, per.baseline)}),
                      "models": {k: str(r.path) for k, r in self.models.files.items()},
                      "model_origins": {k: r.origin for k, r in self.models.files.items()}})
        if self.truth is not None:
            attrs["truth_mae_smoothed"] = self.truth_mae
        if self.decode is not None:  # frames_expected / frames_decoded / truncated
            attrs.update(self.decode.attrs())
        return write_artefact(out_h5, ARTEFACTS["reaction"], arrays, attrs=attrs, units=units,
                              config=_config(self.settings, self.models.xinren,
                                             self.policy_settings,
                                             gestures=self.body is not None), seed=self.seed,
                              inputs=[input_record(p) for p in _inputs(info, self.models.files)])

    def _write_video(self, path: Path, progress: Progress | None) -> None:
        from ..hoap3 import arm_joint_indices, head_joint_indices

        per, sched, hoap, info = self.perception, self.schedule, self.hoap, self.info
        robot = self.models.robot
        il, ir = arm_joint_indices(robot, "left"), arm_joint_indices(robot, "right")
        ih = head_joint_indices(robot)
        span = max(2, int(round(10.0 * info.fps)))  # the sparkline shows the last 10 s
        probs = top = None
        if self.expression is not None:
            probs, top = self.expression.probabilities, self.expression.top()
        base, names = self.base, self.action_names
        body = self.body
        labels = None if body is None else body.labels()
        depth = io_depth()
        frames: Iterable = iter_frames(info.path, info.fps, self.settings.frame_limit,
                                       read_ahead=depth)
        if progress is not None:
            frames = progress(frames, total=per.n_frames, desc="annotated.mp4", unit="frame")
        with VideoSink(path, info.fps, queue_frames=depth) as sink:
            for fr in frames:
                i = fr.index
                if i >= per.n_frames:
                    break
                gi = int(sched.gesture[i])
                g = sched.gestures[gi] if gi >= 0 else None
                head = np.zeros(3)
                head[: ih.size] = hoap.q[i, ih]
                sink.write(annotate_frame(
                    fr.image, landmarks=per.landmarks[i] if per.face_found[i] else None,
                    box=per.box[i] if per.face_found[i] else None, raw=float(per.raw_level[i]),
                    smoothed=float(self.smoothed[i]), band=self.band,
                    gesture=None if g is None else g.kind,
                    clock=float(sched.clock[i]) if g is not None else 0.0,
                    duration=g.duration if g is not None else 0.0, hold=bool(sched.hold[i]),
                    q_left=hoap.q[i, il], q_right=hoap.q[i, ir], head=head,
                    servos=self.xinren.servos[i], time_s=fr.time,
                    verdict="" if g is None else ("ok" if hoap.ok[gi] else "LIMIT"),
                    history=self.smoothed[max(0, i + 1 - span):i + 1],
                    trusted=bool(per.trusted[i]) or not bool(per.face_found[i]),
                    faces=None if self.faces is None else [
                        (k, p.box[i], float(self.faces.smoothed[k][i]), k == self.faces.person)
                        for k, p in self.faces.perceptions.items() if p.face_found[i]],
                    expression=(None if top is None or not top[i] else
                                (str(top[i]), float(np.nanmax(probs[i])))),
                    base=None if base is None else {
                        "intent": str(base.intent[i]), "grid": base.grid_size,
                        "action": names[base.action[i]] if base.action[i] >= 0 else "",
                        "robot": base.robot_xy[i], "heading": int(base.heading[i]),
                        "person": base.person_xy[i]},
                    pose=None if body is None else {
                        "keypoints": body.pose.keypoints[i],
                        "intent": (None if not labels[i] else
                                   (str(labels[i]), float(np.max(body.probabilities[i]))))}))
            if sink.n_frames != per.n_frames:
                raise InputError(f"{info.path}: decoded {sink.n_frames} frames on the second "
                                 f"pass, {per.n_frames} on the first")
            sink.close()

    def summary(self, folder: str | Path | None = None) -> str:
        """The one line ``emoreact react`` prints."""
        per, n = self.perception, self.n_frames
        found = int(per.face_found.sum())
        kinds = [g.kind for g in self.schedule.gestures]
        ok = self.hoap.ok
        m = self.xinren.metrics
        gated = self.settings.max_novelty > 0
        where = f"wrote {folder}/: " if folder is not None else f"{self.info.path.name}: "
        msg = (f"{where}{n} frames, face in {found} ({100.0 * found / n:.0f} %), "
               f"trusted {100.0 * per.trusted_fraction:.0f} % of them"
               f"{'' if gated else ' (no gating)'}, "
               f"perception {n / per.seconds:.0f} frames/s; {kinds.count('sad')} sad and "
               f"{kinds.count('happy')} happy gesture(s), "
               f"{'all verified' if ok.all() else f'{int((~ok).sum())} failing verification'}"
               f"; XIN-REN G^S {m['G_S']:.1f} G^T {m['G_T']:.1f} G^D {m['G_D']:.1f} %")
        if self.truth is not None:
            msg += f"; MAE vs truth {self.truth_mae:.3f}"
        if self.decode is not None and self.decode.truncated:
            msg += f"; TRUNCATED: {self.decode.decoded} of {self.decode.expected} frames decoded"
        if self.faces is not None:
            msg += (f"; {len(self.faces.ids)} face(s), reacting to face {self.faces.person} "
                    f"({self.faces.rule})")
        if self.expression is not None:
            counts = sorted(self.expression.counts().items(), key=lambda kv: -kv[1])
            shown = ", ".join(f"{c} {100.0 * v / max(found, 1):.0f} %" for c, v in counts[:3])
            msg += f"; expression {shown or 'none'}"
        if self.base is not None:
            moving = int(np.count_nonzero(self.base.action >= 0))
            intents = ", ".join(f"{k} {int(np.sum(self.base.intent == k))}"
                                for k in ("approach", "avoid", "hold"))
            msg += f"; base {intents} frames, moving on {moving}"
        if self.body is not None:
            msg += f"; pose in {int(self.body.pose.present.sum())} frames"
            if self.body.top is None:
                msg += f", no intent ({self.body.unavailable})"
            else:
                counts = sorted(self.body.counts().items(), key=lambda kv: -kv[1])
                msg += (", intent " + (", ".join(f"{c} {v}" for c, v in counts) or "none")
                        + f" frames (none in the first {self.body.window - 1})")
        files = self.models.files
        return msg + "; models: " + ", ".join(
            [f"{k} {r.origin}" + ("" if r.origin == "shipped" else f" ({r.path})")
             for k, r in files.items()]
            + [f"{k} none" for k in ("classifier", "policy") if getattr(files, k) is None])


@stage_threads()
def react_video(video: str | Path | VideoInfo, *, models: ReactionModels,
                settings: ReactSettings | None = None, seed: int = 0,
                progress: Progress | None = None, policy=None) -> Reaction:
    """React to a video: read the face's emotion frame by frame and plan both robots.

    Per frame: Haar face detection, guarded AAM tracking, the geometric features (seed 000 §3),
    the network's level (§4) and the out-of-range gate; the trusted levels are smoothed; the
    HOAP-3 gestures (kind and speed from the level, seed 000 §5) are scheduled, planned and
    verified by inverse dynamics; the XIN-REN servo series imitates the face (seed 001).
    With ``settings.faces = "all"`` every face is tracked with a stable id and read on its own
    (:func:`perceive_faces`); the robots react to the person :func:`choose_person` picks, and
    ``Reaction.faces`` holds every face's record.
    With a classifier among the models, every face frame's expression class probabilities
    (seed 002's CNN on the landmark-aligned crop, classified in batches); with a policy, the
    mobile base's per-frame plan from the smoothed level and the face's position (seed 003,
    :func:`emoreact.pipeline.policy.plan_base`). With a gesture model (``react --gestures``),
    the person's pose on every frame in the same pass (BlazePose, its region of interest from the
    face's landmark box) and their gesture intent per frame by the LSTM (seed 002 §4); the base's
    plan then also reads the intent (a wave calls it, a stop halts it: ``plan_base``'s rule).

    Parameters
    ----------
    video : path or VideoInfo
        A video OpenCV decodes, or a folder of frames (:func:`probe_video`).
    models : ReactionModels
        :meth:`ReactionModels.load` (load once, react to many videos).
    settings : ReactSettings, optional
        Default ``ReactSettings()``.
    seed : int
        The run's seed; the XIN-REN robot-face simulation draws from its named stream
        ``"react.xinren"`` (:mod:`emoreact.pipeline.streams`). Stored in ``reaction.h5``.
    progress : callable, optional
        ``progress(iterable, total=, desc=, unit=)`` wrapping the frame loop (e.g. tqdm).
    policy : PolicySettings, optional
        The ``[policy]`` settings of the base's plan (``neutral_band``, ``plan_*``; default
        ``PolicySettings()``); used only when ``models.policy`` is loaded.

    Returns
    -------
    Reaction

    Raises
    ------
    InputError
        A video that cannot be read; :class:`NoFaceError` when no frame has a face.
    ConfigError
        A gesture model with ``faces = "all"`` (:func:`check_gestures`).

    Warns
    -----
    EmoreactWarning
        With a gesture model, a clip shorter than its window or without any pose: no intent
        (the reaction and its pose are still made).
    """
    s = ReactSettings() if settings is None else settings
    check_gestures(s, models.gestures is not None)
    info = video if isinstance(video, VideoInfo) else probe_video(video, float(s.folder_fps))
    limit = s.frame_limit
    check_playable(info, limit)  # a 1-2 frame video fails here, not after all the work
    decode = DecodeReport()
    n_expected = min(info.n_frames, limit) if limit else info.n_frames
    from ..aam import shape_features

    frames: Iterable = iter_frames(info.path, float(s.folder_fps), limit, report=decode,
                                   read_ahead=io_depth())
    if progress is not None:
        frames = progress(frames, total=n_expected, desc=f"react {info.path.stem}", unit="frame")
    faces = None
    # the classifier's crops are cut while each frame is in memory, classified in batches
    crops = None if models.classifier is None else ExpressionCrops(models.classifier)
    # the body's pose is read on each frame while it is in memory: no second decode
    body_pose = None if models.gestures is None else BodyPose(models.pose)
    if s.faces == "all":  # every face its own track and trace; the robots react to one person
        from ._faces import perceive_faces

        faces = perceive_faces(frames, models.aam, models.emotion, settings=s, fps=info.fps,
                               frame_size=(info.width, info.height), features_fn=shape_features,
                               on_face=crops)
        per = faces.perceptions[faces.person]
    else:
        tracker = GuardedTracker(models.aam, s)
        per = perceive(frames, tracker, models.emotion, lost_residual=tracker.lost_residual,
                       features_fn=shape_features, baseline_frames=int(s.baseline_frames),
                       baseline_estimator=s.baseline_estimator,
                       baseline_bandwidth=float(s.baseline_bandwidth),
                       max_novelty=float(s.max_novelty),
                       max_residual_ratio=float(s.max_residual_ratio),
                       max_residual_z=float(s.max_residual_z), on_face=crops,
                       on_image=body_pose)
    expression = None
    if crops is not None:
        t_cls = time.perf_counter()
        expression = crops.finish(per.n_frames, models.classifier.class_names)
        expression.person = 0 if faces is None else faces.person
        # the last batch is part of the perception (as the network's level is)
        per.seconds += time.perf_counter() - t_cls
    body = None
    if body_pose is not None:
        t_body = time.perf_counter()
        body = body_pose.finish(models.gestures, source=info.path.name)
        per.seconds += time.perf_counter() - t_body  # the LSTM is part of the perception too
        if body.top is None:
            warnings.warn(f"{body.unavailable}: no gesture intent in this reaction",
                          EmoreactWarning, stacklevel=2)
    fps = info.fps
    t_plan = time.perf_counter()
    # untrusted readings (inputs out of the training range) are "no reading" for the level
    smoothed = smooth_level(per.gated_level, fps, s)
    if faces is not None:
        faces.smoothed = {k: (smoothed if k == faces.person else
                              smooth_level(p.gated_level, fps, s))
                          for k, p in faces.perceptions.items()}
    law, cache, tcfg = gesture_law(models.library, models.robot, s.neutral_band or None)
    band = tuple(float(b) for b in tcfg.neutral_band)
    onset = max(1, int(round(float(s.onset_s) * fps)))
    sched = schedule_reactions(smoothed, per.face_found, fps, law, trusted=per.trusted,
                               onset_frames=onset, onset_evidence=float(s.onset_evidence),
                               band=band)
    hoap = plan_hoap3(sched, cache, models.library, models.robot)
    xin = imitate_face(per.landmarks, per.face_found, smoothed, models.fk, band=band,
                       xinren=models.xinren, fps=fps,
                       rng=stream(seed, "react.xinren"), min_neutral=int(s.neutral_min_frames))
    psettings = _plan_settings(models.policy is not None, policy)
    base = None
    if psettings is not None:  # the mobile base follows the same smoothed level as the HOAP-3
        base = base_plan(per.box, smoothed, frame_width=info.width, policy=models.policy,
                         settings=psettings, fps=fps,
                         intent=None if body is None or body.top is None
                         else body.actionable_labels())
    plan_seconds = time.perf_counter() - t_plan
    return Reaction(info=info, settings=s, models=models, seed=int(seed), decode=decode,
                    perception=per,
                    smoothed=smoothed, schedule=sched, hoap=hoap, xinren=xin, band=band,
                    truth=_truth_beside(info.path, per.n_frames), plan_seconds=plan_seconds,
                    faces=faces, expression=expression, base=base, policy_settings=psettings,
                    body=body)
