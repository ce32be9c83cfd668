"""The XIN-REN servo series that imitates the tracked face (seed 001, Algorithm 2).

The tracked 68 iBUG landmarks are retargeted to the robot's 48 feature points
(:func:`emoreact.pipeline.xinren.retarget_68_to_48`) relative to the person's neutral face, the
smooth IK (:func:`emoreact.pipeline.xinren.imitate`) turns the target shapes into seven servo
commands, and the face-robot simulator — the stand-in for the physical head — plays them so the
similarity indicators G^S, G^T, G^D (Eq. 19 and §IV) compare what the robot's face really did
with the targets.

The seed takes the neutral face as "the sequence's initial shape"; a video need not start neutral,
so here it is the median (after similarity alignment) of the frames whose smoothed level lies in
the neutral band, or of the ``min_neutral`` frames nearest level 3 when fewer are in the band.
On frames without a face the robot holds: the IK runs on the face frames only and the commands
are repeated over the frames between (before the first face: the rest commands ``C0``); the
target there is the last seen face (the neutral one before the first), so the indicators compare
a held face with a held robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import NoFaceError
from ..xinren import XinrenSettings

__all__ = ["XinrenPlan", "neutral_face", "imitate_face"]


@dataclass
class XinrenPlan:
    """The XIN-REN plan.

    Attributes
    ----------
    servos : ndarray, shape (n_frames, 7)
        Commands 0..255.
    targets : ndarray, shape (n_frames, 48, 2)
        Retargeted target shapes S*(t), robot face-region px.
    robot : ndarray, shape (n_frames, 48, 2)
        The simulated robot face's tracked, aligned shapes while playing ``servos``.
    neutral68 : ndarray, shape (68, 2)
        The person's neutral face used for retargeting, px.
    neutral_frames : int
        How many frames it was the median of.
    metrics : dict
        ``G_S``, ``G_T``, ``G_D`` in percent.
    """

    servos: np.ndarray
    targets: np.ndarray
    robot: np.ndarray
    neutral68: np.ndarray
    neutral_frames: int
    metrics: dict


def neutral_face(landmarks: np.ndarray, face_found: np.ndarray, smoothed: np.ndarray,
                 band: tuple[float, float], min_frames: int = 5) -> tuple[np.ndarray, int]:
    """The person's neutral face: aligned median of the neutral-band frames.

    Parameters
    ----------
    landmarks : ndarray, shape (n, 68, 2)
    face_found : ndarray, shape (n,) bool
    smoothed : ndarray, shape (n,)
    band : (float, float)
    min_frames : int
        Fewer in-band frames than this: use the ``min_frames`` frames nearest level 3.

    Returns
    -------
    neutral68 : ndarray, shape (68, 2)
        In the pixel frame of the first chosen frame.
    n_used : int
    """
    from ..aam import align_similarity, apply_similarity

    ok = np.asarray(face_found, bool) & np.isfinite(smoothed)
    idx = np.flatnonzero(ok & (smoothed >= band[0]) & (smoothed <= band[1]))
    if idx.size < max(1, min_frames):
        cand = np.flatnonzero(ok)
        if cand.size == 0:
            raise NoFaceError("no face in any frame: no neutral face for XIN-REN")
        idx = np.sort(cand[np.argsort(np.abs(smoothed[cand] - 3.0), kind="stable")[:max(1, min_frames)]])
    ref = np.asarray(landmarks[idx[0]], dtype=np.float64)
    aligned = []
    for i in idx:
        A, t = align_similarity(np.asarray(landmarks[i], np.float64), ref)
        aligned.append(apply_similarity(A, t, np.asarray(landmarks[i], np.float64)))
    return np.median(np.stack(aligned), axis=0), int(idx.size)


def _hold_fill(landmarks: np.ndarray, face_found: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Repeat the last seen face over no-face frames (``first`` before the first face)."""
    out = np.asarray(landmarks, dtype=np.float64).copy()
    last = np.asarray(first, dtype=np.float64)
    for t in range(out.shape[0]):
        if face_found[t]:
            last = out[t]
        else:
            out[t] = last
    return out


def imitate_face(landmarks: np.ndarray, face_found: np.ndarray, smoothed: np.ndarray, fk, *,
                 band: tuple[float, float], xinren: XinrenSettings, fps: float,
                 rng: np.random.Generator, min_neutral: int = 5) -> XinrenPlan:
    """XIN-REN servo series imitating the tracked face, and its similarity indicators.

    Parameters
    ----------
    landmarks : ndarray, shape (n, 68, 2)
        Tracked landmarks, NaN on no-face frames.
    face_found : ndarray, shape (n,) bool
    smoothed : ndarray, shape (n,)
        Smoothed level (chooses the neutral frames).
    fk : FKModel
        From :func:`emoreact.pipeline.xinren.load_fk`; its ``s0``/``c0`` are the robot's rest.
    band : (float, float)
        Neutral band.
    xinren : XinrenSettings
        The IK options (``g``, ``window``, ``poly_degree``, ``solver``...), the simulator
        (``simulator``) and the indicators' ``b_s``, ``b_t``, ``t_d`` — usually the settings the
        FK model was fitted with (:func:`emoreact.pipeline.xinren.fitted_settings`).
    fps : float
        Video frame rate (the simulator's time step is 1 / fps).
    rng : numpy.random.Generator
        The simulator's tracking noise and head motion (stream ``"react.xinren"``).
    min_neutral : int

    Returns
    -------
    XinrenPlan
    """
    from .. import xinren as X

    found = np.asarray(face_found, bool)
    neutral, n_used = neutral_face(landmarks, found, smoothed, band, min_neutral)
    filled = _hold_fill(landmarks, found, neutral)
    targets = X.retarget_68_to_48(filled, neutral, robot_neutral=fk.s0)
    # the IK (and its servo-trajectory predictor, Eq. 11-13) sees the face frames only; on the
    # frames between, the commands are held exactly (before the first face: the rest C0)
    seen = np.flatnonzero(found)
    solved = np.asarray(X.imitate(fk, targets[seen], xinren), dtype=np.float64)
    servos = np.empty((found.size, solved.shape[1]))
    last = np.asarray(fk.c0, dtype=np.float64)
    k = 0
    for t in range(found.size):
        if found[t]:
            last = solved[k]
            k += 1
        servos[t] = last
    sim = X.FaceRobotSimulator(xinren.simulator, rng)
    robot = sim.run(servos, 1.0 / fps, fk.s0)["aligned"]
    metrics = X.similarity_metrics(targets, robot, servos, float(xinren.b_s), float(xinren.b_t),
                                   float(xinren.t_d))
    return XinrenPlan(servos=servos, targets=np.asarray(targets, np.float32),
                      robot=np.asarray(robot, np.float32), neutral68=neutral.astype(np.float32),
                      neutral_frames=n_used, metrics={k: float(v) for k, v in metrics.items()})
