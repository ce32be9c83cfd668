"""The react chain over numpy arrays: perception per frame, then the two robots' plans.

Perception (:func:`perceive`): per frame, Haar detection of the largest face when there is no
track or the track's fit quality drops (inside :class:`emoreact.pipeline.aam.AAMTracker`), the AAM
fit in tracking mode, the geometric features of the fitted shape and the network's level. The
features and the level of a frame depend on that frame's landmarks only, so they are computed for
all frames in one vectorised call after the loop — the same numbers as frame by frame, cheaper.
A network trained with identity normalisation (``subject_baseline = "median"``) reads every frame
relative to the tracked person's neutral, estimated from their features over the video's face
frames (react is an offline batch stage), or over the first ``baseline_frames`` face frames only
(the causal variant a live robot could run: nothing after frame N shapes the baseline). The
estimate is the mode of those features near their median (``baseline_estimator = "mode"``,
:func:`~emoreact.pipeline.emotion.feature_mode`), which a long-held expression does not drag as
it drags the median.

HOAP-3 (:func:`plan_hoap3`): every scheduled gesture is the library's trajectory for exactly the
smoothed level at its start (rebuilt from the stored via points and re-verified by RNEA, retimed
if the library was built with retiming), sampled at the video's frames on the gesture clock; the
robot rests at the library's rest posture between gestures and holds still (q̇ = q̈ = 0) on
frames without a face. Torques are RNEA of the per-frame (q, q̇, q̈).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import NoFaceError
from ._frames import Frame
from ._schedule import ReactionSchedule

__all__ = ["Perception", "perceive", "face_perception", "novelty_score", "trusted_frames",
           "fit_outliers", "residual_spread", "HoapPlan", "plan_hoap3", "gesture_law", "landmark_boxes"]


@dataclass
class Perception:
    """Per-frame perception results (n = frames decoded).

    Attributes
    ----------
    time : ndarray, shape (n,)
        s.
    landmarks : ndarray, shape (n, 68, 2) float32
        Tracked landmarks, px; NaN where no face.
    box : ndarray, shape (n, 4) float32
        Bounding box x, y, w, h of the landmarks, px; NaN where no face.
    residual : ndarray, shape (n,) float32
        AAM texture residual of the fit (fit quality: 0 perfect, ~1 noise); NaN where no fit.
    converged : ndarray, shape (n,) bool
        Residual under the model's quality threshold.
    face_found : ndarray, shape (n,) bool
        A face was fitted with residual <= ``lost_residual``.
    detected : ndarray, shape (n,) bool
        The Haar detector ran on this frame (track start or re-detection).
    iterations : ndarray, shape (n,) int32
    features : ndarray, shape (n, F) float32
        NaN rows where no face.
    feature_names : list of str
    raw_level : ndarray, shape (n,) float32
        The network's level, 1..5; NaN where no face.
    seconds : float
        Wall time of the loop (decoding, detection, fitting) plus features and network.
    baseline : ndarray, shape (F,) float64, or None
        The person's neutral features the network's level is relative to (a ``"median"``
        model; estimated by ``baseline_estimator``); None for a ``"none"`` model.
    baseline_rows : int
        Face frames the baseline is estimated from (0 without one).
    novelty : ndarray, shape (n,) float32
        Input-novelty score ``max_i |z_i|`` of the network's standardised inputs (training-split
        standard deviations, :meth:`EmotionModel.standardised`); NaN where no face.
    trusted : ndarray, shape (n,) bool
        A face frame whose novelty is within ``max_novelty`` and whose fit residual is within
        ``max_residual_ratio`` times the face's median residual and within ``max_residual_z``
        robust sd of it (each gate off at 0): only these frames' levels reach the smoother and
        the scheduler.
    max_novelty : float
        The novelty gate used (0 = off).
    max_residual_ratio : float
        The residual gate used (0 = off; :func:`fit_outliers`).
    residual_median : float
        The face's median fit residual the residual gate is relative to (NaN without faces).
    max_residual_z : float
        The residual's outlier gate used (0 = off; :func:`fit_outliers`).
    residual_spread : float
        The face's robust sd of the residual that gate counts in (NaN without faces).
    fits_rejected : int
        Fits the tracker's plausibility checks refused (0 for a tracker without checks).
    """

    time: np.ndarray
    landmarks: np.ndarray
    box: np.ndarray
    residual: np.ndarray
    converged: np.ndarray
    face_found: np.ndarray
    detected: np.ndarray
    iterations: np.ndarray
    features: np.ndarray
    feature_names: list[str]
    raw_level: np.ndarray
    seconds: float
    baseline: np.ndarray | None = None
    baseline_rows: int = 0
    novelty: np.ndarray | None = None
    trusted: np.ndarray | None = None
    max_novelty: float = 0.0
    fits_rejected: int = 0
    max_residual_ratio: float = 0.0
    residual_median: float = float("nan")
    max_residual_z: float = 0.0
    residual_spread: float = float("nan")

    def __post_init__(self) -> None:
        n = self.time.shape[0]
        if self.novelty is None:
            self.novelty = np.full(n, np.nan, dtype=np.float32)
        if self.trusted is None:
            self.trusted = np.asarray(self.face_found, dtype=bool).copy()

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def gated_level(self) -> np.ndarray:
        """``raw_level`` with NaN on untrusted frames: what the smoother reads, shape (n,)."""
        return np.where(self.trusted, self.raw_level, np.nan).astype(np.float32)

    @property
    def trusted_fraction(self) -> float:
        """Trusted frames over face frames (NaN without any face)."""
        n_face = int(np.count_nonzero(self.face_found))
        return float(np.count_nonzero(self.trusted)) / n_face if n_face else float("nan")


def landmark_boxes(landmarks: np.ndarray) -> np.ndarray:
    """Bounding boxes ``(n, 4)`` x, y, w, h of landmarks ``(n, P, 2)``; NaN rows stay NaN."""
    lm = np.asarray(landmarks, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        lo = lm.min(axis=1)
        hi = lm.max(axis=1)
    return np.concatenate([lo, hi - lo], axis=1).astype(np.float32)


def novelty_score(z: np.ndarray) -> np.ndarray:
    """Input-novelty score ``max_i |z_i|`` per row of standardised inputs ``(n, F)`` -> ``(n,)``.

    The network was fitted on rows whose ``z`` lies within a few training standard deviations; a
    row with even one input far outside that range makes the level an extrapolation (a tanh unit
    fed an unseen input saturates and can swing the level by several steps), so the worst input,
    not an average over inputs, is what decides whether a reading can be trusted. NaN rows stay
    NaN.
    """
    Z = np.abs(np.asarray(z, dtype=np.float64))
    out = np.full(Z.shape[0], np.nan)
    ok = np.all(np.isfinite(Z), axis=1)
    if ok.any():
        out[ok] = Z[ok].max(axis=1)
    return out


#: the residual's robust sd is taken no smaller than this fraction of its median (a still video
#: whose every fit has the same residual would otherwise gate any frame a hair above it)
SPREAD_FLOOR = 0.02


def residual_spread(residual: np.ndarray, reference: float) -> float:
    """The robust sd ``1.4826 MAD`` of ``residual`` ``(n,)`` (its finite values) about
    ``reference``, at least :data:`SPREAD_FLOOR` times ``reference``; NaN without values."""
    r = np.asarray(residual, dtype=np.float64)
    r = r[np.isfinite(r)]
    if not r.size or not np.isfinite(reference):
        return float("nan")
    return max(1.4826 * float(np.median(np.abs(r - reference))), SPREAD_FLOOR * float(reference))


def fit_outliers(residual: np.ndarray, face_found: np.ndarray, max_ratio: float,
                 reference: float, *, max_z: float = 0.0, spread: float = float("nan")
                 ) -> np.ndarray:
    """Face frames whose fit explains the face far worse than its typical frame does.

    The texture residual of a tracked fit stays within a narrow band of its own median while the
    face is in view: on cap12 and its 720p variant (``bench/bench_cameras.py``) the 99th
    percentile is 1.66-1.71 times the median, and no other camera variant there has a frame
    above 2 times. A hand over the mouth or an eye raises it to
    2.3-2.6 times. The points are then fitted to the hand, and the level read from them is not
    the face's. So a face frame above ``max_ratio`` times ``reference`` (the face's median
    residual) is an outlier.

    A model that has not met the person explains their face worse but steadily: with the real
    faces' fold model that never saw cap12's talker, the median residual is 0.59 and its robust
    sd 0.02 (the shipped model: 0.32 and 0.06), and the hand raises it only 1.36 times, yet
    9 robust sd. So a frame more than ``max_z`` robust sd (``spread``, :func:`residual_spread`)
    above the median is an outlier too: 99 % of the covered frames there, none of the frames
    of a warped smile or frown, and 0-0.15 % of the other frames (3 % on the hand-held camera,
    whose fast frames fit worse) under ``bench_cameras.py``'s conditions, with either model.

    Returns ``(n,)`` bool; each test is off when its limit is 0 or its reference is not finite.
    """
    ff = np.asarray(face_found, dtype=bool)
    out = np.zeros(ff.shape, dtype=bool)
    r = np.asarray(residual, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        if max_ratio > 0 and np.isfinite(reference):
            out |= ff & (r > max_ratio * reference)
        if max_z > 0 and np.isfinite(reference) and np.isfinite(spread):
            out |= ff & (r > reference + max_z * spread)
    return out


def trusted_frames(novelty: np.ndarray, face_found: np.ndarray, max_novelty: float) -> np.ndarray:
    """Face frames whose novelty is at most ``max_novelty`` (every face frame when it is 0)."""
    ff = np.asarray(face_found, dtype=bool)
    if not max_novelty > 0:
        return ff.copy()
    nov = np.asarray(novelty, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return ff & np.isfinite(nov) & (nov <= max_novelty)


def perceive(frames: Iterable[Frame], tracker, emotion_model, *, lost_residual: float,
             features_fn: Callable, on_frame: Callable[[int], None] | None = None,
             baseline_frames: int = 0, baseline_estimator: str = "mode",
             baseline_bandwidth: float = 2.0, max_novelty: float = 0.0,
             max_residual_ratio: float = 0.0, max_residual_z: float = 0.0,
             on_face: Callable[[int, int, np.ndarray, np.ndarray], None] | None = None,
             on_image: Callable[[int, np.ndarray, np.ndarray | None], None] | None = None
             ) -> Perception:
    """Read the face and its emotion level in every frame.

    Parameters
    ----------
    frames : iterable of Frame
        E.g. :func:`iter_frames`.
    tracker : AAMTracker
        ``update(gray) -> FitResult | None``, ``reset()``, ``detections`` (count).
    emotion_model : EmotionModel
        ``predict(features, feature_names, baseline=None) -> (n,)`` levels, and ``baseline``
        (``"none"`` or ``"median"``, the rule it was trained with; absent = ``"none"``).
    lost_residual : float
        A fit whose residual exceeds this is "no face" (the track is dropped and the next frame
        re-detects).
    features_fn : callable
        ``shape_features(landmarks (n, 68, 2)) -> (features (n, F), names)``.
    on_frame : callable, optional
        Called with the frame index after each frame (progress).
    baseline_frames : int
        For a ``"median"`` model: 0 = the person's baseline is estimated from all the video's
        face frames; N > 0 = from the first N face frames only (causal). Frames the occlusion
        gate flags are left out. Ignored otherwise.
    baseline_estimator : {"mode", "median"}
        How the person's neutral is estimated from those frames
        (:func:`emoreact.pipeline.emotion.person_baseline`): the densest point of their features
        near the median (mean shift), or the median itself.
    baseline_bandwidth : float
        The mode's kernel, robust sd (:func:`~emoreact.pipeline.emotion.feature_mode`).
    max_novelty : float
        Out-of-range gate on :func:`novelty_score` of the network's standardised inputs: a face
        frame above it is untrusted (its level is not smoothed nor acted on; the face still
        counts for tracking and imitation). 0 = no gating. An ``emotion_model`` without
        ``standardised`` gets no score (NaN) and no gating.
    max_residual_ratio : float
        Occlusion gate (:func:`fit_outliers`): a face frame whose fit residual exceeds this many
        times the face's median residual (over the same face frames as the baseline) is
        untrusted too. 0 = no gating.
    max_residual_z : float
        Its outlier test: also a face frame more than this many robust sd of the residual above
        that median (:func:`residual_spread`, over every face frame). 0 = no gating.
    on_face : callable, optional
        Called on each face frame as ``on_face(face_id, frame, gray, landmarks)`` — face id 0,
        the frame's position, its grey image (H, W) uint8 and the stored landmarks (68, 2)
        float32 — while the frame is still in memory (e.g. :class:`ExpressionCrops`: the
        classifier's aligned crops, classified in batches).
    on_image : callable, optional
        Called on every frame, after its fit, as ``on_image(frame, image, box)`` — the frame's
        position, its BGR image (H, W, 3) uint8 and the face's landmark box (4,) float32
        ``x, y, w, h`` exactly as stored in ``Perception.box`` (None without a face) — e.g.
        :class:`BodyPose`: the person's pose, its region of interest from that box.

    Returns
    -------
    Perception

    Raises
    ------
    NoFaceError
        No face in any frame.
    """
    times, lms, res, conv, found, det, iters = [], [], [], [], [], [], []
    t0 = time.perf_counter()
    n_points = None
    for fr in frames:
        gray = cv2.cvtColor(fr.image, cv2.COLOR_BGR2GRAY)
        before = tracker.detections
        fit = tracker.update(gray)
        det.append(tracker.detections != before)
        times.append(fr.time)
        ok = fit is not None and np.isfinite(fit.residual) and fit.residual <= lost_residual
        if fit is not None:
            n_points = fit.landmarks.shape[0]
            res.append(float(fit.residual))
            conv.append(bool(fit.converged))
            iters.append(int(fit.iterations))
        else:
            res.append(np.nan)
            conv.append(False)
            iters.append(0)
        if ok:
            lms.append(np.asarray(fit.landmarks, dtype=np.float32))
            if on_face is not None:
                on_face(0, len(times) - 1, gray, lms[-1])
        else:
            lms.append(None)
            tracker.reset()  # a lost or drifted track: start over from the detector
        if on_image is not None:
            on_image(len(times) - 1, fr.image,
                     landmark_boxes(lms[-1][None])[0] if ok else None)
        found.append(ok)
        if on_frame is not None:
            on_frame(fr.index)
    n = len(times)
    if n == 0:
        raise NoFaceError("the video has no decodable frames")
    if not any(found):
        raise NoFaceError(f"no face found in any of the {n} frames")
    return face_perception(times, lms, res, conv, found, det, iters, n_points, emotion_model,
                           features_fn=features_fn, baseline_frames=baseline_frames,
                           baseline_estimator=baseline_estimator,
                           baseline_bandwidth=baseline_bandwidth, max_novelty=max_novelty,
                           max_residual_ratio=max_residual_ratio, max_residual_z=max_residual_z,
                           t0=t0, fits_rejected=int(getattr(tracker, "rejected", 0)))


def face_perception(times: list, lms: list, res: list, conv: list, found: list, det: list,
                    iters: list, n_points: int | None, emotion_model, *, features_fn: Callable,
                    baseline_frames: int, max_novelty: float, t0: float,
                    baseline_estimator: str = "mode", baseline_bandwidth: float = 2.0,
                    max_residual_ratio: float = 0.0, max_residual_z: float = 0.0,
                    fits_rejected: int = 0) -> Perception:
    """One face's :class:`Perception` from its per-frame fit records (n frames, at least one a
    face frame): landmarks, features and the network's level of every face frame, in one call.

    Parameters
    ----------
    times : list of float (n,)
    lms : list (n,) of ndarray (P, 2) or None
        Landmarks of the face frames, None elsewhere.
    res, conv, found, det, iters : lists (n,)
        Fit residual (NaN: no fit), converged, face found, detector ran, iterations.
    n_points : int or None
        Landmarks per shape (None: 68).
    emotion_model, features_fn, baseline_frames, max_novelty, baseline_estimator,
    baseline_bandwidth, max_residual_ratio, max_residual_z
        As :func:`perceive` (the baseline and the median residual are this face's own: one
        person).
    t0 : float
        ``time.perf_counter()`` at the loop's start (``seconds`` runs to the end of this call).
    fits_rejected : int
    """
    n = len(times)
    found_a = np.asarray(found, dtype=bool)
    P = n_points or 68
    landmarks = np.full((n, P, 2), np.nan, dtype=np.float32)
    for i, lm in enumerate(lms):
        if lm is not None:
            landmarks[i] = lm
    feats, names = features_fn(landmarks)
    feats = np.asarray(feats, dtype=np.float32)
    level = np.full(n, np.nan, dtype=np.float32)
    residual = np.asarray(res, dtype=np.float32)
    # the occlusion gate's reference: the median residual over the first baseline_frames face
    # frames (all of them at 0), like the baseline's
    ref_rows = np.flatnonzero(found_a & np.isfinite(residual))
    if baseline_frames > 0:
        ref_rows = ref_rows[:baseline_frames]
    res_median = float(np.median(residual[ref_rows])) if ref_rows.size else float("nan")
    # its spread over every face frame, though: a few seconds are too few to estimate it (with
    # baseline_frames = 75, cap12's first 3 s gave a spread that gated 42-65 % of later frames)
    spread = residual_spread(residual[found_a], res_median)
    occluded = fit_outliers(residual, found_a, float(max_residual_ratio), res_median,
                            max_z=float(max_residual_z), spread=spread)
    base, base_rows = None, 0
    if getattr(emotion_model, "baseline", "none") == "median":
        from ..emotion import person_baseline

        # one tracked person per video: their neutral is estimated from their face frames,
        # leaving out those whose points sit on something covering the face
        face_rows = feats[found_a & ~occluded]
        face_rows = face_rows[np.all(np.isfinite(face_rows), axis=1)]
        if baseline_frames > 0:
            face_rows = face_rows[:baseline_frames]
        base = person_baseline(face_rows, baseline_estimator, bandwidth=baseline_bandwidth)
        base_rows = int(face_rows.shape[0])
    kw = {} if base is None else {"baseline": base}
    level[found_a] = np.asarray(emotion_model.predict(feats[found_a], list(names), **kw),
                                dtype=np.float32)
    novelty = np.full(n, np.nan, dtype=np.float32)
    if hasattr(emotion_model, "standardised"):
        # the inputs exactly as the network sees them (same baseline, same x_mean / x_std)
        z = emotion_model.standardised(feats[found_a], list(names), **kw)
        novelty[found_a] = novelty_score(z).astype(np.float32)
    trusted = trusted_frames(novelty, found_a, float(max_novelty)) & ~occluded
    seconds = time.perf_counter() - t0
    return Perception(time=np.asarray(times, dtype=np.float64), landmarks=landmarks,
                      box=landmark_boxes(landmarks), residual=residual,
                      converged=np.asarray(conv, dtype=bool), face_found=found_a,
                      detected=np.asarray(det, dtype=bool),
                      iterations=np.asarray(iters, dtype=np.int32), features=feats,
                      feature_names=list(names), raw_level=level, seconds=seconds,
                      baseline=base, baseline_rows=base_rows, novelty=novelty, trusted=trusted,
                      max_novelty=float(max_novelty), fits_rejected=int(fits_rejected),
                      max_residual_ratio=float(max_residual_ratio), residual_median=res_median,
                      max_residual_z=float(max_residual_z), residual_spread=spread)


# ------------------------------------------------------------------------------------- HOAP-3


@dataclass
class HoapPlan:
    """The HOAP-3 joint plan per frame and the verification of every gesture.

    Attributes
    ----------
    joint_names : list of str (nv,)
    q, qd, qdd : ndarray, shape (n_frames, nv)
        rad, rad/s, rad/s² at each video frame.
    tau : ndarray, shape (n_frames, nv)
        RNEA torques, N m.
    ok : ndarray, shape (G,) bool
        Each gesture's verdict (all limits kept at the library's sample rate).
    verdict : list of str (G,)
        ``"ok"`` or the first violation.
    peak_torque, rms_torque : ndarray, shape (G, nv)
        N m, of each verified gesture trajectory.
    torque_margin : ndarray, shape (G, nv)
        Peak-torque margin (limit − peak), N m.
    nominal_duration : ndarray, shape (G,)
        The level law's duration; the gesture's own differs where it was retimed.
    """

    joint_names: list[str]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    ok: np.ndarray
    verdict: list[str]
    peak_torque: np.ndarray
    rms_torque: np.ndarray
    torque_margin: np.ndarray
    nominal_duration: np.ndarray
    trajectories: list = field(default_factory=list)


def gesture_law(library, robot, neutral_band=None
                ) -> tuple[Callable[[float], tuple[str | None, float]], dict, object]:
    """The scheduler's law backed by the trajectory library.

    Parameters
    ----------
    library : TrajectoryLibrary
    robot : emoreact.pipeline.hoap3.Robot
    neutral_band : (float, float), optional
        Override of the library's stored ``neutral_band`` (e.g. wider, for a network whose
        error on a neutral face exceeds the library's band); the 4–8 s law is unchanged.

    Returns
    -------
    law : callable
        ``level -> (kind, duration)``: :func:`emoreact.pipeline.hoap3.gesture_for_level` with the
        library's stored ``[trajectory]`` settings; the duration is the verified trajectory's own
        (longer than the law's where the library retimes a gesture that breaks a limit).
    cache : dict
        ``level -> Trajectory`` of every gesture decided, for :func:`plan_hoap3`.
    settings : TrajectorySettings
        The ``[trajectory]`` settings the law used.
    """
    from ..hoap3 import gesture_for_level, trajectory_for_level

    settings = library.settings
    if neutral_band is not None and len(neutral_band):
        settings = settings.replace(neutral_band=[float(b) for b in neutral_band])
    cache: dict[float, object] = {}

    def law(level: float):
        kind, _ = gesture_for_level(level, settings)
        if kind is None:
            return None, 0.0
        if level not in cache:
            # rebuilt from the stored via points for exactly this level and re-verified (RNEA)
            cache[level] = trajectory_for_level(robot, library.limits, library.plans, level,
                                                settings)
        return kind, float(cache[level].duration)

    return law, cache, settings


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(x, xp, fp[:, j]) for j in range(fp.shape[1])], axis=1)


def plan_hoap3(schedule: ReactionSchedule, cache: dict, library, robot) -> HoapPlan:
    """Per-frame joint plan and torques of the scheduled gestures.

    Parameters
    ----------
    schedule : ReactionSchedule
    cache : dict
        ``level -> Trajectory`` from :func:`gesture_law` (verified, with ``report``).
    library : TrajectoryLibrary
    robot : emoreact.pipeline.hoap3.Robot

    Returns
    -------
    HoapPlan
    """
    from ..hoap3 import inverse_dynamics, rest_posture

    n, nv = schedule.n_frames, robot.nv
    rest = rest_posture(robot, library.settings)
    q = np.repeat(rest[None], n, axis=0)
    qd = np.zeros((n, nv))
    qdd = np.zeros((n, nv))
    G = len(schedule.gestures)
    ok = np.ones(G, dtype=bool)
    verdict: list[str] = []
    peak = np.zeros((G, nv))
    rms = np.zeros((G, nv))
    margin = np.zeros((G, nv))
    nominal = np.zeros(G)
    trajs = []
    for gi, g in enumerate(schedule.gestures):
        tr = cache[g.level]
        trajs.append(tr)
        rep = tr.report
        ok[gi] = bool(rep.ok)
        verdict.append(rep.worst)
        peak[gi], rms[gi] = rep.peak_torque, rep.rms_torque
        margin[gi] = rep.margins["torque_peak"]
        nominal[gi] = float(tr.nominal_duration or tr.duration)
        frames = np.flatnonzero(schedule.gesture == gi)
        clock = np.clip(schedule.clock[frames], 0.0, tr.duration)
        q[frames] = _interp_rows(clock, tr.t, tr.q)
        moving = ~schedule.hold[frames]  # a held pose does not move
        qd[frames[moving]] = _interp_rows(clock[moving], tr.t, tr.qd)
        qdd[frames[moving]] = _interp_rows(clock[moving], tr.t, tr.qdd)
    # the robot holds its last pose on no-face frames also between gestures: q already rests there
    tau = inverse_dynamics(robot, q, qd, qdd)
    return HoapPlan(joint_names=list(library.joint_names), q=q, qd=qd, qdd=qdd, tau=tau, ok=ok,
                    verdict=verdict, peak_torque=peak, rms_torque=rms, torque_margin=margin,
                    nominal_duration=nominal, trajectories=trajs)
