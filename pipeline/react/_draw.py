"""The annotated video frame: the face with its landmarks, the level as a bar, the HOAP-3 as a
stick figure and the seven XIN-REN servo values as bars.

The stick figure is a front view of the HOAP-3 upper body from its joint angles by simple forward
kinematics with the published arm links (``facts/hoap3.md``: shoulder → elbow 0.111 m, elbow →
hand 0.171 m, shoulders ±0.111 m apart from the centre) and the manual's conventions: q = 0 holds
the arm straight forward, shoulder pitch +90° hangs it down, left roll + is outward (the right arm
mirrors it), torsion turns the elbow's bending plane about the upper arm, elbow flexion is negative.
The chain is ``Ry(pitch) · Rz(±roll) · Rx(torsion)`` then ``Ry(elbow)`` at the elbow, in the torso
frame (x forward, y to the robot's left, z up); the viewer faces the robot, so the robot's left
arm is drawn on the image's right.
"""

from __future__ import annotations

import os
import queue
import threading
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

__all__ = [
    "UPPER_ARM", "FOREARM", "SHOULDER_Y", "SHOULDER_Z",
    "arm_points", "stick_figure", "annotate_frame", "VideoSink", "PANEL_WIDTH", "BODY_LINES",
]

UPPER_ARM = 0.111   # m, ARM_LINK2
FOREARM = 0.171     # m, ARM_LINK3
SHOULDER_Y = 0.111  # m, shoulder from the centre line
SHOULDER_Z = 0.125  # m, shoulder above the waist-pitch axis
PANEL_WIDTH = 320   # px, the side panel beside the video frame
_MIN_HEIGHT = 480   # px, frames smaller than this are enlarged (integer factor) so the panel reads well

_COLOURS = {"sad": (200, 120, 40), "happy": (40, 170, 240), None: (160, 160, 160)}


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def arm_points(q: np.ndarray, side: str) -> np.ndarray:
    """Shoulder, elbow and hand of one 4-DOF HOAP-3 arm in the torso frame.

    Parameters
    ----------
    q : array-like, shape (4,)
        Shoulder pitch, shoulder roll, shoulder torsion, elbow, rad (manual's DH angles).
    side : {"left", "right"}

    Returns
    -------
    ndarray, shape (3, 3)
        Rows: shoulder, elbow, hand; columns x (forward), y (left), z (up), m.
    """
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    pitch, roll, torsion, elbow = (float(v) for v in q)
    sgn = 1.0 if side == "left" else -1.0
    shoulder = np.array([0.0, sgn * SHOULDER_Y, SHOULDER_Z])
    # roll about z turns the arm toward +y: outward for the left arm (roll +), and for the right
    # arm too with its mirrored range (−96…1°, outward is roll −), so one formula serves both
    r_upper = _ry(pitch) @ _rz(roll) @ _rx(torsion)
    elbow_p = shoulder + r_upper @ np.array([UPPER_ARM, 0.0, 0.0])
    hand = elbow_p + r_upper @ _ry(elbow) @ np.array([FOREARM, 0.0, 0.0])
    return np.stack([shoulder, elbow_p, hand])


def stick_figure(q_left: np.ndarray, q_right: np.ndarray,
                 head: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Front-view polylines of the HOAP-3 upper body.

    Parameters
    ----------
    q_left, q_right : array-like, shape (4,)
        Arm joint angles, rad (see :func:`arm_points`).
    head : array-like, shape (3,), optional
        Head torsion (yaw), pitch, roll, rad.

    Returns
    -------
    dict of str to ndarray
        ``"left"``, ``"right"``: (3, 2) shoulder/elbow/hand; ``"torso"``: (5, 2) outline;
        ``"head"``: (1, 2) centre; ``"nose"``: (2, 2) centre → gaze tip. Columns are the image
        plane seen from the front: u = y (robot's left to the right), v = z (up), m.
    """
    out: dict[str, np.ndarray] = {}
    for side, q in (("left", q_left), ("right", q_right)):
        out[side] = arm_points(q, side)[:, 1:]
    out["torso"] = np.array([[-SHOULDER_Y, SHOULDER_Z], [SHOULDER_Y, SHOULDER_Z],
                             [0.07, -0.08], [-0.07, -0.08], [-SHOULDER_Y, SHOULDER_Z]])
    centre = np.array([0.0, SHOULDER_Z + 0.075])
    out["head"] = centre[None, :]
    yaw, pitch, roll = (0.0, 0.0, 0.0) if head is None else (float(v) for v in head)
    gaze = np.array([1.0, 0.0, 0.0])
    gaze = _rz(yaw) @ _ry(pitch) @ _rx(roll) @ gaze
    out["nose"] = np.stack([centre, centre + 0.045 * gaze[1:]])
    return out


# ------------------------------------------------------------------------------------ drawing


def _bar(img: np.ndarray, x: int, y: int, w: int, h: int, frac: float, colour, label: str,
         value: str) -> None:
    cv2.rectangle(img, (x, y), (x + w, y + h), (90, 90, 90), 1)
    if np.isfinite(frac):
        fw = int(round(np.clip(frac, 0.0, 1.0) * (w - 2)))
        if fw > 0:
            cv2.rectangle(img, (x + 1, y + 1), (x + 1 + fw, y + h - 1), colour, -1)
    cv2.putText(img, label, (x - 38, y + h - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (220, 220, 220), 1,
                cv2.LINE_AA)
    cv2.putText(img, value, (x + w + 4, y + h - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                (220, 220, 220), 1, cv2.LINE_AA)


def _level_bar(img: np.ndarray, x: int, y: int, w: int, raw: float, smoothed: float,
               band: tuple[float, float], kind: str | None) -> None:
    h = 16
    cv2.putText(img, "emotion level", (x, y - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (230, 230, 230),
                1, cv2.LINE_AA)

    def px(level: float) -> int:
        return x + int(round((np.clip(level, 1.0, 5.0) - 1.0) / 4.0 * w))

    cv2.rectangle(img, (px(band[0]), y), (px(band[1]), y + h), (70, 70, 70), -1)  # neutral band
    cv2.rectangle(img, (x, y), (x + w, y + h), (120, 120, 120), 1)
    if np.isfinite(smoothed):
        cv2.rectangle(img, (px(3.0), y + 3), (px(smoothed), y + h - 3), _COLOURS.get(kind, (0, 200, 0))
                      if kind else (0, 200, 0), -1)
    if np.isfinite(raw):
        cv2.line(img, (px(raw), y - 2), (px(raw), y + h + 2), (255, 255, 255), 1)
    for lv in range(1, 6):
        cv2.putText(img, str(lv), (px(lv) - 3, y + h + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                    (200, 200, 200), 1, cv2.LINE_AA)
    txt = "raw --" if not np.isfinite(raw) else f"raw {raw:.2f}"
    txt += "  smooth --" if not np.isfinite(smoothed) else f"  smooth {smoothed:.2f}"
    cv2.putText(img, txt, (x, y + h + 26), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (230, 230, 230), 1,
                cv2.LINE_AA)


def _draw_stick(img: np.ndarray, cx: int, cy: int, scale: float, fig: dict[str, np.ndarray],
                colour) -> None:
    def pts(a: np.ndarray) -> np.ndarray:
        return np.stack([cx + a[:, 0] * scale, cy - a[:, 1] * scale], axis=1).round().astype(np.int32)

    cv2.polylines(img, [pts(fig["torso"])], True, (150, 150, 150), 2, cv2.LINE_AA)
    c = pts(fig["head"])[0]
    cv2.circle(img, (int(c[0]), int(c[1])), int(0.05 * scale), (200, 200, 200), 2, cv2.LINE_AA)
    nose = pts(fig["nose"])
    cv2.line(img, tuple(map(int, nose[0])), tuple(map(int, nose[1])), (200, 200, 200), 1, cv2.LINE_AA)
    for side in ("left", "right"):
        a = pts(fig[side])
        cv2.polylines(img, [a], False, colour, 3, cv2.LINE_AA)
        for p in a:
            cv2.circle(img, (int(p[0]), int(p[1])), 3, (255, 255, 255), -1, cv2.LINE_AA)


def _sparkline(img: np.ndarray, x: int, y: int, w: int, h: int, history: np.ndarray,
               band: tuple[float, float]) -> None:
    """The last seconds of the smoothed level, newest at the right, with the neutral band."""
    def py(level):
        return y + h - 1 - (np.clip(level, 1.0, 5.0) - 1.0) / 4.0 * (h - 1)

    cv2.rectangle(img, (x, int(py(band[1]))), (x + w, int(py(band[0]))), (60, 60, 60), -1)
    cv2.rectangle(img, (x, y), (x + w, y + h), (90, 90, 90), 1)
    hist = np.asarray(history, dtype=np.float64)
    n = hist.size
    if n >= 2:
        xs = x + w - (n - 1 - np.arange(n)) * (w / max(n - 1, 1))
        ok = np.isfinite(hist)
        pts = np.stack([xs, py(np.where(ok, hist, 3.0))], axis=1).round().astype(np.int32)
        # draw only the runs with a level (no-face gaps stay empty)
        edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a >= 2:
                cv2.polylines(img, [pts[a:b]], False, (80, 80, 240), 1, cv2.LINE_AA)
    cv2.putText(img, "level, last seconds", (x + 3, y + 11), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                (200, 200, 200), 1, cv2.LINE_AA)


def annotate_frame(image: np.ndarray, *, landmarks: np.ndarray | None, box: np.ndarray | None,
                   raw: float, smoothed: float, band: tuple[float, float],
                   gesture: str | None, clock: float, duration: float, hold: bool,
                   q_left: np.ndarray, q_right: np.ndarray, head: np.ndarray | None,
                   servos: np.ndarray | None, time_s: float, verdict: str = "",
                   history: np.ndarray | None = None, trusted: bool = True,
                   faces: list | None = None, expression: tuple[str, float] | None = None,
                   base: dict | None = None, pose: dict | None = None) -> np.ndarray:
    """One frame of the annotated video.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8
        The video frame (BGR); not modified.
    landmarks : ndarray, shape (68, 2), optional
        Tracked landmarks, px; None without a face.
    box : ndarray, shape (4,), optional
        Face box x, y, w, h px.
    raw, smoothed : float
        Network and smoothed level (NaN when unknown).
    band : (float, float)
        The neutral band drawn on the level bar.
    gesture : str or None
        Kind of gesture playing ("sad", "happy") or None at rest.
    clock, duration : float
        Gesture clock and total time, s (ignored at rest).
    hold : bool
        No face this frame: the robots hold their pose.
    q_left, q_right : ndarray, shape (4,)
        HOAP-3 arm angles, rad; ``head`` (3,) yaw, pitch, roll or None.
    servos : ndarray, shape (7,), optional
        XIN-REN servo values 0..255.
    time_s : float
        Video time, s.
    verdict : str
        Short HOAP-3 verification verdict of the playing gesture (e.g. "ok", "torque").
    history : ndarray, shape (k,), optional
        The smoothed level of the last k frames up to this one (NaN: no face), drawn as a
        sparkline when the panel has room.
    trusted : bool
        False when the level reading of this face frame is out of the network's training range
        (``[react] max_novelty``): the frame says so, since that reading is not acted on.
    faces : list of (int, ndarray (4,), float, bool), optional
        ``react --faces all``: every face seen this frame as ``(id, box, smoothed level,
        is the person)``; each box is labelled with its id and level (the person's in the box
        colour, the others' grey).
    expression : (str, float), optional
        The classifier's top class and its probability on this face frame, written under the
        face box.
    base : dict, optional
        The mobile base this frame, drawn as a small grid map in the frame's lower right corner:
        ``intent`` (str), ``action`` (its name, "" when not moving), ``robot`` (x, y) cells,
        ``heading`` (0..7, x 45° counter-clockwise from +x), ``person`` (x, y) cells or NaN,
        ``grid`` (cells per side).
    pose : dict, optional
        ``react --gestures``: ``keypoints`` (33, 4) the person's BlazePose landmarks this frame
        (x, y px, visibility, presence; NaN: no pose), drawn as the shoulders, arms and hips
        (:data:`BODY_LINES`); ``intent`` (name, probability) of the gesture intent or None
        (before the first full window), written in the frame's upper right corner.

    Returns
    -------
    ndarray, shape (k H, k W + 320, 3), uint8
        The frame enlarged by the smallest integer k giving at least 480 px height, and the panel.
    """
    h, w = image.shape[:2]
    k = max(1, int(np.ceil(_MIN_HEIGHT / h)))
    frame = image if k == 1 else cv2.resize(image, (w * k, h * k), interpolation=cv2.INTER_NEAREST)
    frame = frame.copy()
    H, W = frame.shape[:2]
    if landmarks is not None and np.isfinite(landmarks).all():
        # rounded at once (np.rint rounds half to even, as round() did point by point)
        for x, y in np.rint(np.asarray(landmarks, dtype=np.float64) * k).astype(int).tolist():
            cv2.circle(frame, (x, y), 2 if k == 1 else 3, (0, 255, 0), -1, cv2.LINE_AA)
    if box is not None and np.isfinite(box).all():
        x, y, bw, bh = (np.asarray(box, dtype=np.float64) * k).round().astype(int)
        cv2.rectangle(frame, (x, y), (x + bw, y + bh), (255, 200, 0), 1)
    for fid, fbox, level, person in faces or ():
        if not np.isfinite(fbox).all():
            continue
        x, y, bw, bh = (np.asarray(fbox, dtype=np.float64) * k).round().astype(int)
        colour = (255, 200, 0) if person else (170, 170, 170)
        if not person:
            cv2.rectangle(frame, (x, y), (x + bw, y + bh), colour, 1)
        label = f"#{fid}" + ("" if not np.isfinite(level) else f" {level:.1f}")
        for c, t in (((0, 0, 0), 3), (colour, 1)):  # outlined: readable on any background
            cv2.putText(frame, label, (x, max(12, y - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, t,
                        cv2.LINE_AA)
    if expression is not None and box is not None and np.isfinite(box).all():
        x, y, bw, bh = (np.asarray(box, dtype=np.float64) * k).round().astype(int)
        label = f"{expression[0]} {expression[1]:.2f}"
        for c, t in (((0, 0, 0), 3), ((255, 255, 255), 1)):
            cv2.putText(frame, label, (x, min(H - 24, y + bh + 16)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.5, c, t, cv2.LINE_AA)
    if base is not None:
        _base_map(frame, base)
    if pose is not None:
        _body(frame, pose, k)
    if hold:
        cv2.putText(frame, "no face: robots hold", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (0, 0, 255), 2, cv2.LINE_AA)
    elif not trusted:
        cv2.putText(frame, "level untrusted (out of training range)", (8, 22),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 165, 255), 1, cv2.LINE_AA)
    cv2.putText(frame, f"t={time_s:6.2f}s", (8, H - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                (255, 255, 255), 1, cv2.LINE_AA)
    panel = np.full((H, PANEL_WIDTH, 3), 30, dtype=np.uint8)
    _level_bar(panel, 14, 22, PANEL_WIDTH - 28, raw, smoothed, band, gesture)
    if gesture is None:
        title = "HOAP-3: rest"
    else:
        title = f"HOAP-3: {gesture} {clock:4.1f}/{duration:.1f}s"
        if verdict:
            title += f" [{verdict}]"
    cv2.putText(panel, title, (10, 84), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (230, 230, 230), 1,
                cv2.LINE_AA)
    fig = stick_figure(q_left, q_right, head)
    y0 = H - 8 - 7 * 14
    # the figure reaches from the hands raised (z = 0.41 m) to the hands hanging (-0.16 m) and
    # 0.39 m to each side (arms stretched out): fit that box between the title and the servos
    scale = max(60.0, min((y0 - 24 - 92) / 0.59, (PANEL_WIDTH / 2 - 6) / 0.395))
    _draw_stick(panel, PANEL_WIDTH // 2, 92 + int(0.42 * scale), scale, fig,
                _COLOURS.get(gesture, (160, 160, 160)))
    top = 92 + int(0.59 * scale) + 14
    if history is not None and y0 - 24 - top >= 36:
        _sparkline(panel, 10, top, PANEL_WIDTH - 20, y0 - 24 - top, history, band)
    cv2.putText(panel, "XIN-REN servos", (10, y0 - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                (230, 230, 230), 1, cv2.LINE_AA)
    for i in range(7):
        v = np.nan if servos is None else float(servos[i])
        _bar(panel, 52, y0 + 14 * i, PANEL_WIDTH - 96, 10, v / 255.0, (80, 200, 120),
             f"s{i + 1}", "--" if not np.isfinite(v) else f"{v:3.0f}")
    return np.concatenate([frame, panel], axis=1)


#: MediaPipe Pose landmark pairs drawn on the frame: shoulders, arms to the wrists, the flanks
#: and the hips (indices of ``emoreact.pipeline.gestures.LANDMARK_NAMES``)
BODY_LINES = ((11, 12), (11, 13), (13, 15), (12, 14), (14, 16), (11, 23), (12, 24), (23, 24))
#: a landmark is drawn when its visibility reaches this (MediaPipe's drawing utility's 0.5)
BODY_MIN_VISIBILITY = 0.5


def _body(frame: np.ndarray, pose: dict, k: int) -> None:
    """The pose's upper-body lines and joints (in place, frame enlarged k times) and the intent
    label in the upper right corner."""
    kp = np.asarray(pose["keypoints"], dtype=np.float64)
    if np.isfinite(kp[:, :2]).all():
        seen = kp[:, 2] >= BODY_MIN_VISIBILITY
        xy = (kp[:, :2] * k).round().astype(int)
        for a, b in BODY_LINES:
            if seen[a] and seen[b]:
                cv2.line(frame, tuple(map(int, xy[a])), tuple(map(int, xy[b])), (255, 0, 255), 2,
                         cv2.LINE_AA)
        for j in sorted({j for pair in BODY_LINES for j in pair}):
            if seen[j]:
                cv2.circle(frame, tuple(map(int, xy[j])), 3, (255, 255, 255), -1, cv2.LINE_AA)
    intent = pose.get("intent")
    text = "intent: --" if intent is None else f"intent: {intent[0]} {intent[1]:.2f}"
    W = frame.shape[1]
    (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    for c, t in (((0, 0, 0), 3), ((255, 255, 255), 1)):  # outlined: readable on any frame
        cv2.putText(frame, text, (max(0, W - tw - 8), 22), cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, t,
                    cv2.LINE_AA)


_INTENT_COLOURS = {"approach": (80, 200, 80), "avoid": (60, 60, 230), "hold": (170, 170, 170)}


def _base_map(frame: np.ndarray, base: dict, cell: int = 10) -> None:
    """The mobile base's grid in the lower right corner of ``frame`` (in place): the person's
    cell coloured by the intent, the base as a dot with its heading, y up as in the policy's
    grid; its intent and action written above."""
    g = int(base["grid"])
    H, W = frame.shape[:2]
    side = g * cell
    x0, y0 = W - side - 8, H - side - 8
    if x0 < 0 or y0 < 20:
        return
    region = frame[y0:y0 + side, x0:x0 + side]
    # dimmed underneath: the map reads on any frame
    region[:] = (region.astype(np.uint16) // 3).astype(np.uint8)
    for j in range(g + 1):
        cv2.line(frame, (x0 + j * cell, y0), (x0 + j * cell, y0 + side), (90, 90, 90), 1)
        cv2.line(frame, (x0, y0 + j * cell), (x0 + side, y0 + j * cell), (90, 90, 90), 1)

    def centre(xy) -> tuple[int, int]:
        return (int(round(x0 + (float(xy[0]) + 0.5) * cell)),
                int(round(y0 + (g - 0.5 - float(xy[1])) * cell)))

    colour = _INTENT_COLOURS.get(str(base["intent"]), (170, 170, 170))
    person = np.asarray(base["person"], dtype=np.float64)
    if np.isfinite(person).all():
        cx, cy = centre(person)
        cv2.rectangle(frame, (cx - cell // 2 + 1, cy - cell // 2 + 1),
                      (cx + cell // 2 - 1, cy + cell // 2 - 1), colour, -1)
    rx, ry = centre(base["robot"])
    a = np.deg2rad(45.0 * int(base["heading"]))
    tip = (int(round(rx + 0.9 * cell * np.cos(a))), int(round(ry - 0.9 * cell * np.sin(a))))
    cv2.circle(frame, (rx, ry), max(2, cell // 3), (255, 255, 255), -1, cv2.LINE_AA)
    cv2.line(frame, (rx, ry), tip, (255, 255, 255), 1, cv2.LINE_AA)
    text = f"base: {base['intent']}" + (f" ({base['action']})" if base.get("action") else "")
    for c, t in (((0, 0, 0), 3), (colour, 1)):
        cv2.putText(frame, text, (max(0, x0 - 60), y0 - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.42, c, t,
                    cv2.LINE_AA)


class VideoSink:
    """An MP4 writer that only appears under its final name once it is complete.

    Frames go to ``<name>.partial.mp4``; :meth:`close` renames it to ``path``, :meth:`abort` (or
    an exception inside a ``with`` block) deletes it, so an interrupted run never leaves an
    annotated video that looks complete. With ``queue_frames`` > 0 the frames are encoded in a
    background thread, up to that many waiting (OpenCV encodes with the GIL released, so on a
    second core the encoding of frame i overlaps the drawing of frame i + 1); the file is the
    same either way.
    """

    def __init__(self, path: str | os.PathLike, fps: float, fourcc: str = "mp4v",
                 queue_frames: int = 0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(self.path.stem + ".partial" + self.path.suffix)
        self.fps = float(fps)
        self.fourcc = fourcc
        self._writer: cv2.VideoWriter | None = None
        self._queue_frames = int(queue_frames)
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        self._failed: BaseException | None = None
        self.n_frames = 0

    def _encode(self) -> None:
        while True:
            frame = self._queue.get()
            if frame is None:
                return
            if self._failed is None:
                try:
                    self._writer.write(frame)
                except BaseException as exc:  # raised in the caller's thread, at its next call
                    self._failed = exc

    def _join(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None
        if self._failed is not None:
            exc, self._failed = self._failed, None
            raise exc

    def write(self, frame: np.ndarray) -> None:
        if self._writer is None:
            h, w = frame.shape[:2]
            self._writer = cv2.VideoWriter(os.fspath(self.partial),
                                           cv2.VideoWriter_fourcc(*self.fourcc), self.fps, (w, h))
            if not self._writer.isOpened():
                raise InputError(f"{self.path}: OpenCV cannot write {self.fourcc!r} video here")
            self._size = (w, h)
            if self._queue_frames > 0:
                self._queue = queue.Queue(maxsize=self._queue_frames)
                self._thread = threading.Thread(target=self._encode, name="emoreact-encode",
                                                daemon=True)
                self._thread.start()
        if (frame.shape[1], frame.shape[0]) != self._size:
            raise ValueError(f"frame size {frame.shape[1]}x{frame.shape[0]} != {self._size}")
        if self._failed is not None:
            self._join()
        frame = np.ascontiguousarray(frame)
        if self._thread is not None:
            self._queue.put(frame)
        else:
            self._writer.write(frame)
        self.n_frames += 1

    def close(self) -> Path:
        if self._writer is None:
            raise InputError(f"{self.path}: no frames to write")
        try:
            self._join()
        except BaseException:
            self.abort()
            raise
        self._writer.release()
        self._writer = None
        os.replace(self.partial, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self._join()
        except BaseException:  # the run is failing already: its own error is the one to show
            pass
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        self.partial.unlink(missing_ok=True)

    def __enter__(self) -> "VideoSink":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:  # noqa: ANN001
        if exc_type is not None:
            self.abort()
