"""Haar-cascade face detection (seed §2.B, Viola & Jones via OpenCV) and the box-to-shape
initialisation learned on the training set."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from ._procrustes import align_similarity, apply_similarity

__all__ = ["FALLBACK_CASCADES", "HaarDetector", "detect_faces", "min_face_side", "init_shape_from_box",
           "learn_box_template", "match_box"]

#: OpenCV's own frontal-face cascades (``cv2.data.haarcascades``) a detector may fall back on
#: when ``haarcascade_frontalface_default`` finds no face (``[fit_aam] fallback_cascade``)
FALLBACK_CASCADES: tuple[str, ...] = ("haarcascade_frontalface_alt2", "haarcascade_frontalface_alt")


@lru_cache(maxsize=4)
def _cascade(name: str = "haarcascade_frontalface_default") -> cv2.CascadeClassifier:
    path = cv2.data.haarcascades + name + ".xml"
    cc = cv2.CascadeClassifier(path)
    if cc.empty():
        raise InputError(f"{path}: cannot load OpenCV's Haar frontal-face cascade")
    return cc


def min_face_side(shape: tuple[int, ...], min_size_frac: float, min_size_max_px: float) -> int:
    """The smallest face side (px) the cascade looks for in an image of ``shape``:
    ``min_size_frac`` of its shorter side, at most ``min_size_max_px`` (0: no cap), at least
    20 px (the cascade's 24 px window, less its margin)."""
    side = min(shape[:2]) * float(min_size_frac)
    if min_size_max_px > 0:
        side = min(side, float(min_size_max_px))
    return max(20, int(side))


def detect_faces(gray: np.ndarray, *, scale_factor: float = 1.05, min_neighbors: int = 4,
                 min_size_frac: float = 0.2, min_size_max_px: float = 0.0,
                 window: tuple[int, int, int, int] | None = None, max_side: float = 0.0,
                 fallback: str = "") -> np.ndarray:
    """Frontal faces found by OpenCV's Haar cascade, largest first.

    Parameters
    ----------
    gray : ndarray, shape (H, W) uint8 (BGR ``(H, W, 3)`` is converted)
    scale_factor, min_neighbors : cascade parameters
    min_size_frac, min_size_max_px : float
        Smallest face side as a fraction of the shorter image side, capped at
        ``min_size_max_px`` px when > 0 (:func:`min_face_side`).
    window : (x0, y0, x1, y1) of int, optional
        Scan only this part of the image (pixel bounds, end exclusive; clipped to the image),
        for the same face sizes as the whole image (the floor is the whole image's). Boxes are
        returned in image pixels. The cascade's cost is its number of windows, so a window
        around a tracked face costs a fraction of a whole frame.
    max_side : float
        Largest face side looked for, px (0 = no limit).
    fallback : str
        Another of OpenCV's frontal-face cascades (:data:`FALLBACK_CASCADES`) run with the same
        parameters where the default one finds no face; "" = none. On the 140 real faces the
        default cascade misses 6, four of them of one dark-skinned person;
        ``haarcascade_frontalface_alt2`` finds two of those, and on the other 133 faces both
        find its boxes are 0.975 ± 0.031 of the default's width, centred within 0.02 widths, so
        the box template learned on the default's boxes places a fit from either.

    Returns
    -------
    ndarray, shape (k, 4) float32
        Boxes ``x, y, w, h`` in pixels; ``k = 0`` when there is no face.
    """
    img = np.asarray(gray)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    side = min_face_side(img.shape, min_size_frac, min_size_max_px)
    x0 = y0 = 0
    if window is not None:
        h, w = img.shape
        x0, y0 = max(0, int(window[0])), max(0, int(window[1]))
        x1, y1 = min(w, int(window[2])), min(h, int(window[3]))
        if x1 - x0 < side or y1 - y0 < side:     # no face of the allowed sizes fits in it
            return np.zeros((0, 4), np.float32)
        img = img[y0:y1, x0:x1]
    big = max(int(max_side), side) if max_side > 0 else 0
    for name in ("haarcascade_frontalface_default",) + ((fallback,) if fallback else ()):
        boxes = _cascade(name).detectMultiScale(img, scaleFactor=scale_factor,
                                                minNeighbors=min_neighbors,
                                                minSize=(side, side), maxSize=(big, big))
        boxes = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
        if len(boxes):
            break
    boxes[:, :2] += (x0, y0)
    order = np.argsort(-(boxes[:, 2] * boxes[:, 3]), kind="stable")
    return boxes[order]


@dataclass(frozen=True)
class HaarDetector:
    """The Haar-cascade parameters a model was built with (``[fit_aam] scale_factor``,
    ``min_neighbors``, ``min_size_frac``, ``min_size_max_px``, ``fallback_cascade``; the model
    stores them in ``meta["detector"]``, see :attr:`~._model.AAM.detector`; a model stored
    before ``min_size_max_px`` existed reads it as 0, no cap, and one stored without
    ``fallback`` has none).

    Values are kept as given (a stored int stays an int), so :meth:`as_dict` gives back exactly
    what was stored.
    """

    scale_factor: float
    min_neighbors: int
    min_size_frac: float
    min_size_max_px: float = 0.0
    fallback: str = ""

    def __post_init__(self) -> None:
        # the one check of the name (settings, a loaded model): it becomes a file path
        if self.fallback not in ("",) + FALLBACK_CASCADES:
            raise ConfigError(f"[fit_aam] fallback_cascade: unknown {self.fallback!r} "
                              f"(known: \"\" = none, {', '.join(FALLBACK_CASCADES)})")

    def __call__(self, gray: np.ndarray, window: tuple[int, int, int, int] | None = None,
                 max_side: float = 0.0) -> np.ndarray:
        """Faces in ``gray`` (only in ``window`` and at most ``max_side`` px, if given), largest
        first: :func:`detect_faces` with these parameters."""
        return detect_faces(gray, scale_factor=self.scale_factor,
                            min_neighbors=self.min_neighbors, min_size_frac=self.min_size_frac,
                            min_size_max_px=self.min_size_max_px, window=window,
                            max_side=max_side, fallback=self.fallback)

    def min_side(self, shape: tuple[int, ...]) -> int:
        """The smallest face side (px) looked for in an image of ``shape``."""
        return min_face_side(shape, self.min_size_frac, self.min_size_max_px)

    def at_least(self, shape: tuple[int, ...], px: float) -> "HaarDetector":
        """This detector for images of ``shape``, looking only for faces of at least ``px``
        besides its own floor (a tracker's face is about a known size: the small scales, most
        of the cascade's windows, are skipped)."""
        short = min(shape[:2])
        frac = float(self.min_size_frac)
        if self.min_size_max_px > 0 and short * frac > self.min_size_max_px:
            frac = float(self.min_size_max_px) / short          # the cap binds on this image
        return replace(self, min_size_frac=max(frac, float(px) / short), min_size_max_px=0.0)

    @property
    def primary(self) -> "HaarDetector":
        """This detector without its fallback cascade (the box template is learned on the
        default cascade's boxes alone)."""
        return replace(self, fallback="")

    def as_dict(self) -> dict[str, Any]:
        """The parameters as :func:`detect_faces` keywords (the model's ``meta["detector"]``;
        ``fallback`` only when set, as models stored before it have none)."""
        d = asdict(self)
        if not d["fallback"]:
            del d["fallback"]
        return d


def init_shape_from_box(model, box: np.ndarray) -> np.ndarray:
    """Initial landmarks ``(P, 2)`` for a face box ``(x, y, w, h)``: the learned box template
    (a similarity image of the mean shape, in box units) placed in the box."""
    x, y, w, h = (float(v) for v in np.asarray(box).ravel()[:4])
    return model.box_template * np.array([w, h]) + np.array([x, y])


def match_box(boxes: np.ndarray, landmarks: np.ndarray) -> int:
    """Index of the detection belonging to a face with known ``landmarks``: the box containing the
    landmark centroid whose centre is nearest to it, or -1."""
    if len(boxes) == 0:
        return -1
    c = landmarks.mean(axis=0)
    centres = boxes[:, :2] + boxes[:, 2:] / 2
    inside = ((boxes[:, 0] <= c[0]) & (c[0] <= boxes[:, 0] + boxes[:, 2])
              & (boxes[:, 1] <= c[1]) & (c[1] <= boxes[:, 1] + boxes[:, 3]))
    if not inside.any():
        return -1
    d = np.where(inside, np.hypot(*(centres - c).T), np.inf)
    return int(np.argmin(d))


def learn_box_template(mean_shape: np.ndarray, boxes: np.ndarray,
                       landmarks: np.ndarray) -> np.ndarray:
    """The box-to-shape similarity: the similarity image of the mean shape that best fits (least
    squares) the training shapes expressed in their detection boxes' units.

    Parameters
    ----------
    mean_shape : ndarray, shape (P, 2)
    boxes : ndarray, shape (n, 4)
        One matched detection per training face.
    landmarks : ndarray, shape (n, P, 2)

    Returns
    -------
    ndarray, shape (P, 2)
        Template in box units.
    """
    u = (landmarks - boxes[:, None, :2]) / boxes[:, None, 2:]
    target = u.mean(axis=0)
    A, t = align_similarity(mean_shape, target)
    return apply_similarity(A, t, mean_shape)
