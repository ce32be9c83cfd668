"""Several faces in one video (``react --faces all``): every face its own guarded AAM track with a
stable id, its own level trace, and one person the robots react to.

Tracking (:class:`FaceTracks`)
    Each face is a :class:`GuardedTracker` confined to a window around its face (its landmark box
    grown by :data:`REGION_MARGIN` box widths on every side: a face moves at most ``max_jump`` box
    widths a frame, so the window holds it for ten frames of the fastest allowed motion) and blind
    to the other tracks' faces (a detection centred in another track's box is not its own). Within
    its window a track runs exactly the single-face rules (adaptive threshold, plausibility checks,
    restarts, periodic re-anchoring). Two tracks whose boxes overlap by an IoU over
    :data:`MERGE_IOU` have caught one face: the younger (higher id) is ended.

Finding faces
    The Haar detector runs on the whole frame while no face is tracked (after ``absent_after``
    frames without any, on one frame in ``absent_scan_every``: :class:`AbsentScan`) and every
    ``redetect_every`` frames (new people walking in; 0 = only while no face is tracked); while a
    face lost less than ``reid_s`` ago may come back, it also runs every frame in a window around
    where that face was (:meth:`FaceTracks._near`: the only place the identity rule could give
    it back). The tracks of one frame share the detector's boxes (one cascade run per setting). A box that is not centred in a tracked face nor
    holds one's centre (the cascade's nested boxes of one face are one face) starts a new track,
    up to ``max_faces`` at once, largest first.

Identity (the documented rule)
    Ids count up from 0 in order of first appearance and are never reused for another person. A
    face found again gets the id of a face lost at most ``reid_s`` seconds before when (1) its box
    centre lies within ``reid_distance`` widths of the lost face's last box (position) and (2) the
    normalised cross-correlation of their appearance patches — the grey face box resized to 16×16
    (:func:`appearance`), the lost face's as a running mean over its frames — is at least
    ``reid_similarity`` (appearance); among several the nearest. Otherwise the face is a new
    person.

The person (:func:`choose_person`)
    The robots react to one face for the whole video (a robot that switched people mid-gesture
    would mix two persons' levels in one smoothed trace): with ``person = "largest"`` the face of
    the largest median box area, with ``"centre"`` the face whose median box centre lies nearest
    the frame's centre — both among the faces seen on at least half as many frames as the most
    seen one (a face crossing the picture for a moment is not the person); or the face id given.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..errors import InputError, NoFaceError
from ._frames import Frame
from ._run import Perception, face_perception
from ._settings import ReactSettings
from ._track import AbsentScan, GuardedTracker

__all__ = ["APPEARANCE_SIDE", "MERGE_IOU", "REGION_MARGIN", "FaceSet", "FaceTracks", "appearance",
           "box_iou", "choose_person", "face_arrays", "face_rows", "perceive_faces"]

#: a track's detector window: its face box grown by this many box widths (heights) on each side
REGION_MARGIN = 1.0
#: two tracks whose face boxes overlap by more than this IoU are one face
MERGE_IOU = 0.5
#: side of the appearance patch, px
APPEARANCE_SIDE = 16
#: weight of the newest frame in a track's running appearance
APPEARANCE_RATE = 0.2


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boxes ``x, y, w, h``."""
    ax1, ay1 = a[0] + a[2], a[1] + a[3]
    bx1, by1 = b[0] + b[2], b[1] + b[3]
    iw = max(0.0, min(ax1, bx1) - max(a[0], b[0]))
    ih = max(0.0, min(ay1, by1) - max(a[1], b[1]))
    inter = iw * ih
    union = a[2] * a[3] + b[2] * b[3] - inter
    return float(inter / union) if union > 0 else 0.0


def _centre(box: np.ndarray) -> np.ndarray:
    return np.asarray(box[:2], np.float64) + np.asarray(box[2:], np.float64) / 2


def _inside(point: np.ndarray, box: np.ndarray) -> bool:
    return bool(box[0] <= point[0] <= box[0] + box[2] and box[1] <= point[1] <= box[1] + box[3])


def appearance(gray: np.ndarray, box: np.ndarray) -> np.ndarray:
    """A face's appearance patch: the grey pixels of ``box`` (x, y, w, h) resized to 16×16 (area
    averaging), zero mean, unit norm, shape (256,) float32 — the dot product of two is their
    normalised cross-correlation (-1..1), blind to brightness and contrast."""
    h, w = gray.shape[:2]
    x0, y0 = int(max(0, np.floor(box[0]))), int(max(0, np.floor(box[1])))
    x1, y1 = int(min(w, np.ceil(box[0] + box[2]))), int(min(h, np.ceil(box[1] + box[3])))
    out = np.zeros(APPEARANCE_SIDE * APPEARANCE_SIDE, np.float32)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return out
    v = cv2.resize(gray[y0:y1, x0:x1], (APPEARANCE_SIDE, APPEARANCE_SIDE),
                   interpolation=cv2.INTER_AREA).astype(np.float32).ravel()
    v -= v.mean()
    norm = float(np.linalg.norm(v))
    return v / norm if norm > 0 else out


def _landmark_box(lm: np.ndarray) -> np.ndarray:
    lo, hi = lm.min(axis=0), lm.max(axis=0)
    return np.array([lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]], np.float64)


@dataclass
class _Track:
    id: int
    tracker: GuardedTracker
    box: np.ndarray           # landmark box of the last face frame, x y w h
    look: np.ndarray          # running appearance (unit norm)
    lost_at: int = -1         # frame it was lost (tracks in FaceTracks.lost)

    def seen(self, gray: np.ndarray, fit) -> None:
        self.box = _landmark_box(fit.landmarks)
        v = (1 - APPEARANCE_RATE) * self.look + APPEARANCE_RATE * appearance(gray, self.box)
        n = float(np.linalg.norm(v))
        self.look = v / n if n > 0 else v


class FaceTracks:
    """Every face of a video, each a :class:`GuardedTracker` with a stable id (rules in the
    module's docstring).

    Parameters
    ----------
    model : AAM
    settings : ReactSettings
        Tracking keys as for one face, and ``max_faces``, ``reid_s``, ``reid_distance``,
        ``reid_similarity``, ``redetect_every``.
    fps : float
        Frame rate (``reid_s`` in frames).

    Attributes
    ----------
    active : dict of int to _Track
        Faces tracked on the last frame.
    lost : dict of int to _Track
        Faces lost within ``reid_s``, which a new face may take over.
    searches : int
        Searches for new faces (whole frame, or around faces lost a moment ago).
    reidentified : int
        Faces found again under their old id.
    merged : int
        Tracks ended because they had caught another track's face.
    rejected : int
        Fits refused by the tracks' plausibility checks.
    """

    def __init__(self, model, settings: ReactSettings, fps: float):
        self.model, self.s = model, settings
        self.reid_frames = int(round(float(settings.reid_s) * float(fps)))
        self.every = int(settings.redetect_every)
        # an empty scene is searched on every absent_scan_every-th frame after absent_after
        self.absent = AbsentScan(settings.absent_after, settings.absent_scan_every)
        self.max_faces = int(settings.max_faces)
        self.lost_residual = float(settings.lost_residual)
        self.active: dict[int, _Track] = {}
        self.lost: dict[int, _Track] = {}
        self.frame = -1
        self.next_id = 0
        self.searches = self.reidentified = self.merged = 0
        self._rejected_ended = 0
        self._boxes: dict = {}  # this frame's detections, by detector (tracks share them)

    def _boxes_of(self, gray: np.ndarray, detector) -> np.ndarray:
        if detector not in self._boxes:
            self._boxes[detector] = detector(gray)
        return self._boxes[detector].copy()

    @property
    def rejected(self) -> int:
        live = sum(t.tracker.rejected for t in (*self.active.values(), *self.lost.values()))
        return self._rejected_ended + live

    def _region(self, box: np.ndarray, shape) -> tuple[int, int, int, int]:
        h, w = shape[:2]
        mx, my = REGION_MARGIN * box[2], REGION_MARGIN * box[3]
        return (int(max(0, np.floor(box[0] - mx))), int(max(0, np.floor(box[1] - my))),
                int(min(w, np.ceil(box[0] + box[2] + mx))),
                int(min(h, np.ceil(box[1] + box[3] + my))))

    def _ok(self, fit) -> bool:
        return fit is not None and bool(np.isfinite(fit.residual)) and \
            fit.residual <= self.lost_residual

    def _others(self, fid: int) -> np.ndarray:
        boxes = [t.box for k, t in self.active.items() if k != fid]
        return np.array(boxes, np.float32).reshape(-1, 4)

    def update(self, gray: np.ndarray) -> dict[int, tuple]:
        """Track every face in one frame.

        Returns
        -------
        dict of int to (FitResult or None, bool found, bool detected)
            Per face id with a record this frame: its fit (also a refused one: its residual is
            kept), whether it is a face frame, and whether its detector ran.
        """
        self.frame += 1
        self._boxes.clear()
        out: dict[int, tuple] = {}
        for fid in sorted(self.active):
            tr = self.active[fid]
            tk = tr.tracker
            tk.region, tk.exclude = self._region(tr.box, gray.shape), self._others(fid)
            before = tk.detections
            fit = tk.update(gray)
            det = tk.detections != before
            if self._ok(fit):
                tr.seen(gray, fit)
                out[fid] = (fit, True, det)
            else:
                tk.reset()
                out[fid] = (fit, False, det)
                tr.lost_at = self.frame
                self.lost[fid] = self.active.pop(fid)
        self._merge(out)
        recent = [t for t in self.lost.values() if self.frame - t.lost_at <= self.reid_frames]
        periodic = self.every > 0 and self.frame % self.every == 0
        if len(self.active) < self.max_faces:
            if (not self.active and self.absent.due()) or (self.active and periodic):
                detector = self.model.detector if self.active else self.absent.detector(self.model.detector)
                self._search(gray, out, self._boxes_of(gray, detector))
            elif recent and self.active:
                self._search(gray, out, self._near(gray, recent))
        self.absent.seen(bool(self.active))
        for fid in [k for k, t in self.lost.items() if self.frame - t.lost_at > self.reid_frames]:
            self._rejected_ended += self.lost.pop(fid).tracker.rejected
        return out

    def _merge(self, out: dict) -> None:
        ids = sorted(self.active)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                if a in self.active and b in self.active and \
                        box_iou(self.active[a].box, self.active[b].box) > MERGE_IOU:
                    ended = self.active.pop(b)  # the younger track caught the older one's face
                    self._rejected_ended += ended.tracker.rejected
                    fit, _, det = out[b]
                    out[b] = (fit, False, det)
                    self.merged += 1

    def _near(self, gray: np.ndarray, lost: list[_Track]) -> np.ndarray:
        """Detections where faces lost a moment ago could be taken back: around each, a window
        of its box grown by ``reid_distance`` + 1/2 widths (a face centred at the rule's limit
        still fits), for faces at least ``min_face`` of its size (they come back about the size
        they left at) — a fraction of the whole frame's cascade windows, every frame of the
        loss. Largest first."""
        det, found = self.model.detector, []
        h, w = gray.shape[:2]
        for t in lost:
            bw = float(t.box[2])
            m = (float(self.s.reid_distance) + 0.5) * bw
            x0, y0 = int(max(0, t.box[0] - m)), int(max(0, t.box[1] - m))
            x1 = int(min(w, np.ceil(t.box[0] + t.box[2] + m)))
            y1 = int(min(h, np.ceil(t.box[1] + t.box[3] + m)))
            sub = gray[y0:y1, x0:x1]
            px = max(20, int(float(self.s.min_face) * bw))
            if min(sub.shape[:2]) < px:
                continue
            b = replace(det, min_size_frac=(px + 0.5) / min(sub.shape[:2]), min_size_max_px=0.0)(sub)
            b[:, :2] += np.array([x0, y0], np.float32)
            found.append(b)
        boxes = np.concatenate(found) if found else np.zeros((0, 4), np.float32)
        return boxes[np.argsort(-(boxes[:, 2] * boxes[:, 3]), kind="stable")]

    def _search(self, gray: np.ndarray, out: dict, boxes: np.ndarray) -> None:
        """New tracks for the faces among ``boxes`` (largest first) no track holds, re-identified
        or new; a new track's first fit starts from these very boxes."""
        self.searches += 1
        taken: list[np.ndarray] = [t.box for t in self.active.values()]
        for box in boxes:
            if len(self.active) >= self.max_faces:
                break
            c = _centre(box)
            # a nested box of a face already taken (tracked, or started just now) is that face
            if any(_inside(c, t) or _inside(_centre(t), box) for t in taken):
                continue
            tk = GuardedTracker(self.model, self.s)
            tk.boxes_of = lambda g, d, b=boxes: b.copy()
            tk.region = self._region(np.asarray(box, np.float64), gray.shape)
            tk.exclude = np.array(taken, np.float32).reshape(-1, 4)
            fit = tk.update(gray)
            tk.boxes_of = self._boxes_of
            if not self._ok(fit):
                self._rejected_ended += tk.rejected
                continue
            lbox = _landmark_box(fit.landmarks)
            if any(_inside(_centre(lbox), t) for t in taken):
                continue  # the fit slid onto a tracked face
            look = appearance(gray, lbox)
            fid = self._reidentify(lbox, look)
            if fid is None:
                fid, self.next_id = self.next_id, self.next_id + 1
            else:
                self._rejected_ended += self.lost.pop(fid).tracker.rejected
                self.reidentified += 1
            self.active[fid] = _Track(fid, tk, lbox, look)
            out[fid] = (fit, True, True)
            taken.append(lbox)

    def _reidentify(self, box: np.ndarray, look: np.ndarray) -> int | None:
        best, best_d = None, np.inf
        for fid, t in self.lost.items():
            if self.frame - t.lost_at > self.reid_frames:
                continue
            d = float(np.linalg.norm(_centre(box) - _centre(t.box))) / max(float(t.box[2]), 1e-6)
            sim = float(look @ t.look)
            if d <= float(self.s.reid_distance) and sim >= float(self.s.reid_similarity) and \
                    d < best_d:
                best, best_d = fid, d
        return best


@dataclass
class FaceSet:
    """The faces of a video (``react --faces all``) and the person the robots react to.

    Attributes
    ----------
    ids : list of int (K,)
        Face ids, ascending.
    perceptions : dict of int to Perception
        Each face's own record over all n frames (``face_found`` on its frames only; its
        baseline is its own median).
    person : int
        The id the robots react to.
    rule : str
        How it was chosen: ``"largest"``, ``"centre"`` or ``"id"``.
    searches, reidentified, merged : int
        :class:`FaceTracks` counters.
    smoothed : dict of int to ndarray (n,)
        Each face's smoothed level (filled by :func:`react_video`).
    """

    ids: list[int]
    perceptions: dict[int, Perception]
    person: int
    rule: str
    searches: int = 0
    reidentified: int = 0
    merged: int = 0
    smoothed: dict[int, np.ndarray] = field(default_factory=dict)

    def face_id(self) -> np.ndarray:
        """The person's id on their face frames, -1 elsewhere, shape (n,) int32."""
        per = self.perceptions[self.person]
        return np.where(per.face_found, self.person, -1).astype(np.int32)


def choose_person(perceptions: dict[int, Perception], settings: ReactSettings,
                  frame_size: tuple[int, int]) -> tuple[int, str]:
    """The face the robots react to (rule in the module's docstring).

    Parameters
    ----------
    perceptions : dict of int to Perception
        Per face id.
    settings : ReactSettings
        ``person``: ``"largest"``, ``"centre"`` or a face id.
    frame_size : (width, height)
        px.

    Returns
    -------
    (int, str)
        The id and the rule (``"largest"``, ``"centre"``, ``"id"``).

    Raises
    ------
    InputError
        ``person`` is an id no face has.
    """
    wanted = settings.person_id
    if wanted is not None:
        if wanted not in perceptions:
            raise InputError(f"--person {wanted}: no face has that id (faces: "
                             f"{', '.join(map(str, sorted(perceptions)))})")
        return wanted, "id"
    seen = {k: int(p.face_found.sum()) for k, p in perceptions.items()}
    most = max(seen.values())
    eligible = sorted(k for k, v in seen.items() if 2 * v >= most)
    score = {}
    for k in eligible:
        box = perceptions[k].box[perceptions[k].face_found].astype(np.float64)
        if settings.person == "centre":
            c = box[:, :2] + box[:, 2:] / 2
            centre = np.array(frame_size, np.float64) / 2
            score[k] = float(np.median(np.linalg.norm(c - centre, axis=1)))
        else:
            score[k] = -float(np.median(box[:, 2] * box[:, 3]))
    return min(eligible, key=lambda k: (score[k], k)), str(settings.person)


def perceive_faces(frames: Iterable[Frame], model, emotion_model, *, settings: ReactSettings,
                   fps: float, frame_size: tuple[int, int], features_fn: Callable,
                   on_frame: Callable[[int], None] | None = None,
                   on_face: Callable[[int, int, np.ndarray, np.ndarray], None] | None = None
                   ) -> FaceSet:
    """Read every face and its emotion level in every frame (:class:`FaceTracks`), then choose
    the person (:func:`choose_person`).

    Parameters
    ----------
    frames : iterable of Frame
    model : AAM
    emotion_model : EmotionModel
        As :func:`perceive`; a ``"median"`` model reads each face against its own median.
    settings : ReactSettings
    fps : float
    frame_size : (width, height)
    features_fn : callable
        ``shape_features``.
    on_frame : callable, optional
    on_face : callable, optional
        ``on_face(face_id, frame, gray, landmarks (68, 2) float32)`` on each face frame of each
        face, as :func:`perceive` (the person is chosen only after the loop).

    Returns
    -------
    FaceSet

    Raises
    ------
    NoFaceError
        No frames, or no face in any frame.
    """
    tracks = FaceTracks(model, settings, fps)
    times: list[float] = []
    records: dict[int, list] = {}
    t0 = time.perf_counter()
    n_points = None
    for fr in frames:
        gray = cv2.cvtColor(fr.image, cv2.COLOR_BGR2GRAY)
        for fid, rec in tracks.update(gray).items():
            records.setdefault(fid, []).append((len(times), *rec))
            if rec[0] is not None:
                n_points = rec[0].landmarks.shape[0]
            if on_face is not None and rec[1]:
                on_face(fid, len(times), gray, np.asarray(rec[0].landmarks, dtype=np.float32))
        times.append(fr.time)
        if on_frame is not None:
            on_frame(fr.index)
    n = len(times)
    if n == 0:
        raise NoFaceError("the video has no decodable frames")
    if not records:
        raise NoFaceError(f"no face found in any of the {n} frames")
    perceptions = {}
    for fid in sorted(records):
        lms: list = [None] * n
        res, conv, iters = [np.nan] * n, [False] * n, [0] * n
        found, det = [False] * n, [False] * n
        for i, fit, ok, detected in records[fid]:
            det[i] = bool(detected)
            if fit is not None:
                res[i], conv[i], iters[i] = float(fit.residual), bool(fit.converged), \
                    int(fit.iterations)
            if ok:
                lms[i], found[i] = np.asarray(fit.landmarks, dtype=np.float32), True
        perceptions[fid] = face_perception(
            times, lms, res, conv, found, det, iters, n_points, emotion_model,
            features_fn=features_fn, baseline_frames=int(settings.baseline_frames),
            baseline_estimator=settings.baseline_estimator,
            baseline_bandwidth=float(settings.baseline_bandwidth),
            max_novelty=float(settings.max_novelty),
            max_residual_ratio=float(settings.max_residual_ratio),
            max_residual_z=float(settings.max_residual_z), t0=t0)
    person, rule = choose_person(perceptions, settings, frame_size)
    return FaceSet(ids=sorted(perceptions), perceptions=perceptions, person=person, rule=rule,
                   searches=tracks.searches, reidentified=tracks.reidentified,
                   merged=tracks.merged)


def face_arrays(faces: FaceSet, arrays: dict, units: dict, attrs: dict) -> None:
    """Add the faces' records to ``reaction.h5``'s ``(arrays, units, attrs)`` (K faces, n frames).

    ``face_id`` (n,) int32: the person's id on their face frames, -1 elsewhere (the per-frame
    arrays of the file are that person's); ``faces/id`` (K,) int32; per face and frame
    ``faces/face_found``, ``faces/detected``, ``faces/trusted`` (K, n) bool, ``faces/box``
    (K, n, 4) px, ``faces/landmarks`` (K, n, 68, 2) px, ``faces/residual``, ``faces/raw_level``,
    ``faces/novelty``, ``faces/smoothed_level`` (K, n) float32 (NaN where the face is not seen);
    attributes ``faces`` ("all"), ``person`` (the rule), ``person_id``, ``n_faces``,
    ``face_searches``, ``faces_reidentified``, ``faces_merged``.
    """
    pers = [faces.perceptions[k] for k in faces.ids]
    arrays["face_id"] = faces.face_id()
    arrays["faces/id"] = np.array(faces.ids, dtype=np.int32)
    for name, get, dtype in (("face_found", lambda p: p.face_found, bool),
                             ("detected", lambda p: p.detected, bool),
                             ("trusted", lambda p: p.trusted, bool),
                             ("box", lambda p: p.box, np.float32),
                             ("landmarks", lambda p: p.landmarks, np.float32),
                             ("residual", lambda p: p.residual, np.float32),
                             ("raw_level", lambda p: p.raw_level, np.float32),
                             ("novelty", lambda p: p.novelty, np.float32)):
        arrays[f"faces/{name}"] = np.stack([np.asarray(get(p), dtype) for p in pers])
    arrays["faces/smoothed_level"] = np.stack(
        [np.asarray(faces.smoothed[k], np.float32) for k in faces.ids])
    units.update({"faces/box": "px", "faces/landmarks": "px", "faces/raw_level": "level 1..5",
                  "faces/novelty": "training sd", "faces/smoothed_level": "level 1..5"})
    attrs.update({"faces": "all", "person": faces.rule, "person_id": int(faces.person),
                  "n_faces": len(faces.ids), "face_searches": int(faces.searches),
                  "faces_reidentified": int(faces.reidentified),
                  "faces_merged": int(faces.merged)})


def face_rows(faces: FaceSet) -> dict[str, np.ndarray]:
    """Columns of ``faces.csv``: one row per face per frame it is seen on, by frame then id —
    ``frame``, ``time_s``, ``face_id``, ``person`` (1: the face the robots react to), the box,
    ``fit_residual``, ``raw_level``, ``novelty``, ``trusted``, ``smoothed_level``."""
    rows = [(i, k) for k in faces.ids for i in np.flatnonzero(faces.perceptions[k].face_found)]
    rows.sort()
    fr = np.array([r[0] for r in rows], dtype=np.int64)
    ids = np.array([r[1] for r in rows], dtype=np.int64)

    def col(get) -> np.ndarray:
        return np.array([get(faces.perceptions[k], i) for i, k in rows], dtype=np.float64)

    any_per = faces.perceptions[faces.ids[0]]
    return {"frame": fr, "time_s": any_per.time[fr], "face_id": ids,
            "person": (ids == faces.person),
            "box_x": col(lambda p, i: p.box[i, 0]), "box_y": col(lambda p, i: p.box[i, 1]),
            "box_w": col(lambda p, i: p.box[i, 2]), "box_h": col(lambda p, i: p.box[i, 3]),
            "fit_residual": col(lambda p, i: p.residual[i]),
            "raw_level": col(lambda p, i: p.raw_level[i]),
            "novelty": col(lambda p, i: p.novelty[i]),
            "trusted": np.array([bool(faces.perceptions[k].trusted[i]) for i, k in rows], bool),
            "smoothed_level": np.array([faces.smoothed[k][i] for i, k in rows], np.float64)}
