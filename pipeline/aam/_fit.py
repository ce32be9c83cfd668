"""Fitting an AAM to an image, coarse to fine: per level one algorithm of the fit plan
(:mod:`._algorithms`: project-out and alternating inverse compositional, the regression cascade)
runs on the level's feature image with the model's :class:`~._workspace.FitWorkspace`.

Conventions. At each level the image is resized so the face roughly matches that level's frame;
the state is the landmark set in that image, projected after every update onto the shape model
(a similarity times ``s0 + σ P_s b_s``, ``|b_s|`` clipped to ``shape_clip`` standard deviations).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from ._algorithms import FitAlgorithm, LevelCost, algorithm_class
from ._appearance import FeatureImage
from ._model import AAM, retry_shift_values
from ._workspace import FitWorkspace

__all__ = ["FitResult", "estimated_ms", "feature_view", "fit_aam", "from_level", "level_cost",
           "level_image", "plan_steps", "prepare_image", "retry_starts", "shape_diagonal",
           "texture_residual", "to_level"]


@dataclass
class FitResult:
    """One fit.

    Attributes
    ----------
    landmarks : ndarray, shape (P, 2) float32
        Fitted landmarks in image pixels.
    b_s : ndarray, shape (ks,)
        Shape parameters (Equ. 1) of the fitted shape.
    c : ndarray, shape (kc,)
        Appearance parameters (Equ. 5) from ``b_s`` and the sampled texture's ``b_g``.
    residual : float
        RMS of the normalised texture not explained by the texture model (0 perfect; ~1 noise).
    converged : bool
        ``residual <= model.residual_threshold``: the quality test flagging failed fits.
    iterations : int
        Iterations (gradient steps plus regression stages) over all levels.
    time_ms : float
    level_iterations : tuple of int
        Iterations per level, coarse to fine (summed over the starts of a retried fit).
    starts : int
        Fits run: 1, or 1 + the retry's starts when the first was flagged not converged.
    """

    landmarks: np.ndarray
    b_s: np.ndarray
    c: np.ndarray
    residual: float
    converged: bool
    iterations: int
    time_ms: float = 0.0
    level_iterations: tuple = ()
    starts: int = 1


# ------------------------------------------------------------------------------------ helpers


def prepare_image(image: np.ndarray, channels: int) -> np.ndarray:
    """The image as float32 with the model's channel count (BGR→grey or grey→3 copies)."""
    img = np.asarray(image)
    if img.ndim == 3 and channels == 1:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif img.ndim == 2 and channels == 3:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    return np.ascontiguousarray(img, dtype=np.float32)


#: a level image is the image resized by its scale only below this (area averaging); at or above
#: it the face is sampled bilinearly from the image itself
RESIZE_BELOW = 0.9


def level_image(img: np.ndarray, k: float) -> tuple[np.ndarray, float, float]:
    """``img`` resized by ``k`` (area-averaged) when the face is larger than the frame.

    Returns the image and the x/y maps ``x' = (x + 0.5) kx - 0.5``; faces smaller than the frame
    are sampled bilinearly from the unresized image (k = 1), in training and in fitting alike.
    """
    if k >= RESIZE_BELOW:
        return img, 1.0, 1.0
    h, w = img.shape[:2]
    nw, nh = max(int(round(w * k)), 8), max(int(round(h * k)), 8)
    out = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
    return out, nw / w, nh / h


#: the feature image of a fit is computed on a crop of the level image around the shape, this
#: many shape diagonals beyond its box on every side (plus the filters' reach), so that a large
#: video frame costs no more than a face-sized patch; samples never reach the crop's border
VIEW_MARGIN = 0.1


def feature_view(extractor: FeatureImage, im: np.ndarray, s: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The feature image the fitter samples at one level, and its origin in the level image.

    Parameters
    ----------
    extractor : FeatureImage
    im : ndarray, shape (h, w) or (h, w, 3) float32
        The level image (see :func:`level_image`).
    s : ndarray, shape (P, 2)
        The current shape in level-image pixels; the crop is placed around it.

    Returns
    -------
    features : ndarray, shape (h', w'[, C]) float32
        ``im`` itself for the identity (grey) extractor, else the features of the crop.
    origin : ndarray, shape (2,)
        Level-image position of the crop's pixel (0, 0): ``s_view = s - origin``.
    """
    if extractor.identity:
        return im, np.zeros(2)
    h, w = im.shape[:2]
    x0, y0, x1, y1 = _view_box(s, 6.0, im.shape)
    if x1 - x0 < 8 or y1 - y0 < 8:                       # shape outside the image: whole image
        x0, y0, x1, y1 = 0, 0, w, h
    return extractor(im[y0:y1, x0:x1]), np.array([x0, y0], dtype=np.float64)


def _view_box(s: np.ndarray, extra: float, shape: tuple[int, ...]) -> tuple[int, int, int, int]:
    """Pixel bounds ``(x0, y0, x1, y1)`` (end exclusive, clipped to an image of ``shape``) of
    the box of ``s`` ``(P, 2)`` grown by :data:`VIEW_MARGIN` of its diagonal plus ``extra`` px
    on every side."""
    h, w = shape[:2]
    lo, hi = s.min(axis=0), s.max(axis=0)
    pad = VIEW_MARGIN * float(np.hypot(*(hi - lo))) + extra
    x0, y0 = (int(max(0, np.floor(v - pad))) for v in lo)
    x1, y1 = int(min(w, np.ceil(hi[0] + pad) + 1)), int(min(h, np.ceil(hi[1] + pad) + 1))
    return x0, y0, x1, y1


#: a fit reads only a crop of the image this many start-shape sizes around the start shape's
#: box (plus 4 px): each level moves the shape by at most half its size (``_plausible_step``),
#: so the fit never reaches beyond it, and a face in a large photograph costs little more than
#: in a face-sized image (a face in a 1440x1080 frame, with level_view: one fit 6.6 -> ~4 ms)
FIT_CROP = 1.0


def fit_crop(image: np.ndarray, s: np.ndarray, *, factor: float = FIT_CROP,
             most: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The part of ``image`` a fit from shape ``s`` ``(P, 2)`` reads: ``factor`` shape sizes
    around its box, plus 4 px (a view, no copy), and its origin ``(2,)``: ``s_crop = s -
    origin``. The whole image (origin 0) when the crop would be more than ``most`` of it (by
    default: only where it saves at least half the image, so a face-sized image is fitted on
    the very grid the model was built on) or under 16 px a side."""
    h, w = image.shape[:2]
    lo, hi = s.min(axis=0), s.max(axis=0)
    c, half = (lo + hi) / 2, factor * float(np.max(hi - lo)) + 4
    x0, y0 = int(max(0, c[0] - half)), int(max(0, c[1] - half))
    x1, y1 = int(min(w, c[0] + half + 1)), int(min(h, c[1] + half + 1))
    if x1 - x0 < 16 or y1 - y0 < 16 or (x1 - x0) * (y1 - y0) > most * h * w:
        return image, np.zeros(2)
    return image[y0:y1, x0:x1], np.array([x0, y0], dtype=np.float64)


@dataclass(frozen=True)
class LevelView:
    """One level's feature view of an image (:func:`level_view`) and its pixel maps: a point
    ``s`` of the image is at ``view(s) = to_level(s - offset, kx, ky) - origin`` of
    ``features``."""

    features: np.ndarray
    origin: np.ndarray
    kx: float
    ky: float
    offset: np.ndarray

    def view(self, s: np.ndarray) -> np.ndarray:
        """Image pixels ``(P, 2)`` -> view pixels."""
        return to_level(s - self.offset, self.kx, self.ky) - self.origin

    def image(self, v: np.ndarray) -> np.ndarray:
        """View pixels ``(P, 2)`` -> image pixels (the inverse of :meth:`view`)."""
        return from_level(v + self.origin, self.kx, self.ky) + self.offset


def level_view(extractor: FeatureImage, img: np.ndarray, s: np.ndarray, k: float,
               channels: int) -> LevelView:
    """The feature image a fit samples at a level of scale ``k`` around shape ``s`` ``(P, 2)``
    (image px; several shapes stacked get one view around all of them), from ``img`` (any
    dtype, converted by :func:`prepare_image` to ``channels``).

    A downscaled level (``k <`` :data:`RESIZE_BELOW`, :func:`level_image`) resizes only the
    part of the image the view needs (its margin plus the area filter's reach), not the whole
    image: a face in an HD frame or a photograph then costs about what a face-sized image does.
    The crop's pixel grid is the image's (integer offset), so the level image is the whole
    image's resized up to the resampling grid's phase.
    """
    h, w = img.shape[:2]
    off = np.zeros(2)
    if k < RESIZE_BELOW:
        # the view's margin in image px (feature_view's 6 level px, the area filter's 2) + 2
        x0, y0, x1, y1 = _view_box(s, (6.0 + 2.0) / k + 2.0, img.shape)
        # only where it saves at least half the resizing: a face-sized image is resized whole,
        # on the very pixel grid the model was built on
        if x1 - x0 >= 16 and y1 - y0 >= 16 and 2 * (x1 - x0) * (y1 - y0) <= h * w:
            img, off = img[y0:y1, x0:x1], np.array([x0, y0], dtype=np.float64)
    im, kx, ky = level_image(prepare_image(img, channels), k)
    fim, origin = feature_view(extractor, im, to_level(s - off, kx, ky))
    return LevelView(fim, origin, kx, ky, off)


def to_level(s: np.ndarray, kx: float, ky: float) -> np.ndarray:
    """Image pixels -> level-image pixels of :func:`level_image`'s maps ``kx, ky``."""
    return (s + 0.5) * np.array([kx, ky]) - 0.5


def from_level(s: np.ndarray, kx: float, ky: float) -> np.ndarray:
    """Level-image pixels -> image pixels (the inverse of :func:`to_level`)."""
    return (s + 0.5) / np.array([kx, ky]) - 0.5


def shape_diagonal(s: np.ndarray) -> float:
    """Bounding-box diagonal of a shape ``(P, 2)``, in its units."""
    ext = s.max(axis=0) - s.min(axis=0)
    return float(np.hypot(*ext))


def _plausible_step(before: np.ndarray, after: np.ndarray, max_scale: float = 1.5,
                    max_shift: float = 0.5) -> bool:
    """Divergence guard for one level: the fitted shape must be finite, keep its size within a
    factor ``max_scale`` and move its centroid by at most ``max_shift`` of its size."""
    if not math.isfinite(float(after.sum())):   # a NaN or inf anywhere makes the sum one
        return False
    d0, d1 = shape_diagonal(before), shape_diagonal(after)
    if not (d0 / max_scale <= d1 <= d0 * max_scale):
        return False
    shift = (after.sum(axis=0) - before.sum(axis=0)).tolist()
    return math.hypot(*shift) / len(after) <= max_shift * d0


def texture_residual(model: AAM, image: np.ndarray, landmarks: np.ndarray) -> float:
    """Texture residual (the fit-quality score) of ``landmarks`` on ``image`` at the finest level."""
    lv = model.workspace.finest
    img = prepare_image(image, model.channels)
    k = model.scales[-1].factor * model.view_diagonal / max(shape_diagonal(landmarks), 1e-6)
    im, kx, ky = level_image(img, k)
    sl = to_level(np.asarray(landmarks, np.float64), kx, ky)
    fim, origin = feature_view(model.extractor, im, sl)
    return lv.residual(lv.sample(fim, sl - origin))


def plan_steps(plan: list[dict], n_scales: int) -> list[tuple[type[FitAlgorithm], int]]:
    """A fit plan's steps as ``(algorithm class, iterations)``, coarse to fine.

    Parameters
    ----------
    plan : list of dict
        Per level ``{"algorithm": name, "iterations": n}`` (the form :attr:`AAM.plan` is stored
        in); ``iterations`` is ignored by the regression cascade.
    n_scales : int
        The model's level count.

    Raises
    ------
    ConfigError
        A plan of the wrong length, a step without an algorithm name, or an unknown name.
    """
    if len(plan) != n_scales:
        raise ConfigError(f"fit plan has {len(plan)} steps but the model has {n_scales} scales")
    try:
        return [(algorithm_class(step["algorithm"]), int(step["iterations"])) for step in plan]
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"a fit plan step is {{'algorithm': name, 'iterations': n}}, got "
                          f"{plan!r}") from None


def fit_aam(model: AAM, image: np.ndarray, init_shape: np.ndarray, *,
            plan: list[dict] | None = None, clip: float | None = None,
            tol: float | None = None, workspace: FitWorkspace | None = None,
            mirror: bool | None = None, retry: tuple[float, ...] | None = None,
            levels: int | None = None) -> FitResult:
    """Fit ``model`` to ``image`` from ``init_shape``, coarse to fine.

    With ``mirror``, the face is also fitted in the left-right mirrored image (from the mirrored
    start, points relabelled by the iBUG 68-point symmetry) and the two fits, mapped back, are
    averaged: the regressor's errors on a face and on its mirror image are partly independent,
    so their mean is closer to the truth (real faces, 4 subject-disjoint folds: mean NME 0.0371
    -> 0.0353, median 0.0315 -> 0.0285), at about 1.6 times the cost (the two fits share each
    level's image and feature image). The quality score is the texture residual of the averaged
    shape.

    Parameters
    ----------
    model : AAM
    image : ndarray, shape (H, W) or (H, W, 3) uint8/float
        Grey (or BGR, converted to the model's channels).
    init_shape : ndarray, shape (P, 2)
        Starting landmarks in image pixels (e.g. :func:`init_shape_from_box`).
    plan : list of dict, optional
        Per level ``{"algorithm", "iterations"}`` (:func:`plan_steps`); default ``model.plan``
        (chosen at build time by measurement).
    clip : float, optional
        Shape-parameter limit in standard deviations (default :attr:`AAM.shape_clip`).
    tol : float, optional
        Convergence test: stop a level when no landmark moves more than ``tol`` frame pixels
        (default :attr:`AAM.tolerance`).
    workspace : FitWorkspace, optional
        The model's workspace (default :attr:`AAM.workspace`, built on first use).
    mirror : bool, optional
        Average with the mirrored image's fit (see above; 68-point models only); default
        :attr:`AAM.mirror_fit` (``[fit_aam] mirror_fit`` when the model was built).
    retry : tuple of float, optional
        Shifts, as fractions of the start shape's width: a fit flagged not converged is fitted
        again from the start moved by each of them along +x, -x, +y and -y, and the fit with
        the lowest texture residual is kept (:func:`retry_starts`); default
        :attr:`AAM.retry_shifts` (``[fit_aam] retry_shifts``); ``()`` fits once.
    levels : int, optional
        Fit only the finest this many levels (default, None or 0: all of them): for a start
        already within the finest level's reach, such as the last video frame's fit. The
        coarser levels' entries of ``level_iterations`` are then 0.

    Returns
    -------
    FitResult
    """
    t0 = time.perf_counter()
    steps = plan_steps(plan or model.plan, len(model.scales))
    first = 0 if not levels else len(steps) - min(int(levels), len(steps))
    clip = float(model.shape_clip if clip is None else clip)
    tol = float(model.tolerance if tol is None else tol)
    mirror = model.mirror_fit if mirror is None else bool(mirror)
    ws = model.workspace if workspace is None else workspace
    if ws.model is not model:
        raise ValueError("fit_aam: this workspace belongs to another model")
    s = np.asarray(init_shape, dtype=np.float64)
    if not np.all(np.isfinite(s)):
        raise InputError("fit_aam: init_shape contains NaN or inf")
    if mirror:
        check_mirror(model.n_points)
    try:
        shifts = model.retry_shifts if retry is None else retry_shift_values(retry)
    except ValueError as exc:
        raise InputError(f"fit_aam: bad retry shifts: {exc}") from None
    fit = _fit_mirrored_pair if mirror else _fit_levels
    image = np.asarray(image)
    best = _attempt(model, ws, steps, fit, image, s, clip, tol, first)
    total = list(best.per_level)
    n_starts = 1
    if shifts and best.residual > model.residual_threshold:
        # a failed fit is mostly a start outside the cascade's reach (the Haar box off the face's
        # centre): the other starts are scored by the same residual that flagged it
        for start in retry_starts(s, shifts):
            again = _attempt(model, ws, steps, fit, image, start, clip, tol, first)
            total = [a + b for a, b in zip(total, again.per_level)]
            n_starts += 1
            if again.residual < best.residual:
                best = again
    s, off, residual, b_g = best.shape, best.offset, best.residual, best.b_g
    b_s, _, _ = model.shape_params(s, clip=clip)
    c = model.appearance_params(b_s, b_g)
    return FitResult(landmarks=(s + off).astype(np.float32), b_s=b_s.astype(np.float32),
                     c=c.astype(np.float32), residual=residual,
                     converged=bool(residual <= model.residual_threshold),
                     iterations=int(sum(total)), time_ms=(time.perf_counter() - t0) * 1e3,
                     level_iterations=tuple(total), starts=n_starts)


class _Attempt(NamedTuple):
    """One coarse-to-fine fit of :func:`fit_aam` (one start)."""

    shape: np.ndarray      # (P, 2), in the crop's pixels
    offset: np.ndarray     # (2,), the crop's origin in the image
    residual: float        # texture residual (the quality score)
    b_g: np.ndarray        # texture parameters of the final shape
    per_level: list        # iterations per level


def _attempt(model: AAM, ws: FitWorkspace, steps, fit, image: np.ndarray, s: np.ndarray,
             clip: float, tol: float, first: int = 0) -> _Attempt:
    """One coarse-to-fine fit (``fit``: :func:`_fit_levels` or :func:`_fit_mirrored_pair`) of
    ``image`` from image-pixel shape ``s`` ``(P, 2)`` on a crop around it, from level
    ``first`` on."""
    img, off = fit_crop(image, s)
    s, per_level, lv, view = fit(model, ws, steps, img, s - off, clip, tol, first)
    # the quality score of the final shape, in the finest level's feature image
    residual, b_g = lv.explain(lv.sample(view.features, view.view(s)))
    return _Attempt(s, off, residual, b_g, per_level)


def retry_starts(start: np.ndarray, shifts: tuple[float, ...]) -> list[np.ndarray]:
    """The starts of a retried fit: ``start`` ``(P, 2)`` moved by each of ``shifts`` (fractions
    of its width) along +x, -x, +y and -y, in that order for each shift.

    On the real faces' 4 subject-disjoint folds (the shipped settings, mirrored pairs), the best
    of such starts by texture residual lowers the mean NME of the fits first flagged not
    converged; diagonal shifts, rotations (±10-30°) and scalings (0.85-1.15) of the start did
    not help (measured at stop 23).
    """
    w = float(np.ptp(start[:, 0]))
    out = []
    for f in shifts:
        for d in ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)):
            out.append(start + np.array(d) * (f * w))
    return out


def _fit_levels(model: AAM, ws: FitWorkspace, steps, img: np.ndarray, s: np.ndarray,
                clip: float, tol: float, first: int = 0):
    """The coarse-to-fine loop of :func:`fit_aam` from image-pixel shape ``s`` ``(P, 2)``, from
    level ``first`` on: ``(shape, iterations per level, finest level workspace, its
    LevelView)``."""
    d0 = max(shape_diagonal(s), 1e-6)
    per_level = [0] * first
    for lv, sm, (algorithm, iterations) in list(zip(ws.levels, model.scales, steps))[first:]:
        algorithm.check(lv)
        view = level_view(model.extractor, img, s, sm.factor * model.view_diagonal / d0,
                          model.channels)
        s, n = _fit_level(lv, algorithm, iterations, view.features, view.view(s), clip, tol)
        per_level.append(n)
        s = view.image(s)
    return s, per_level, lv, view


def _fit_level(lv, algorithm, iterations: int, features: np.ndarray, start: np.ndarray,
               clip: float, tol: float) -> tuple[np.ndarray, int]:
    """One level's fit from ``start`` (view px, ``(P, 2)``): ``(shape, iterations)``; a diverged
    level is undone (the projected start is passed on) rather than passed on."""
    s_in, _, _, _ = lv.project(start, clip)
    sl, n = algorithm.fit(lv, features, s_in, iterations, clip, tol)
    return (sl if _plausible_step(s_in, sl) else s_in), int(n)


def _fit_mirrored_pair(model: AAM, ws: FitWorkspace, steps, img: np.ndarray, s: np.ndarray,
                       clip: float, tol: float, first: int = 0):
    """:func:`_fit_levels` of the image and of its left-right mirror image together, from shape
    ``s`` ``(P, 2)`` and its mirror: ``(mean shape, iterations per level summed over the pair,
    finest level workspace, the image's LevelView there)``.

    Both fits run level by level on one level image and one feature image: the view is placed
    around both current shapes, and the mirror fit reads the mirrored features
    (:meth:`FeatureImage.mirror`, equal to the features of the mirrored image to rounding) from
    the mirror of its start (points relabelled by the iBUG symmetry), its result mapped back.
    That halves the pair's resizing and feature work, and no mirrored copy of the image is made.
    """
    from ..faces._shape import mirror_points  # here: the faces package is not needed to fit

    d0 = max(shape_diagonal(s), 1e-6)
    t = s                                       # the mirror fit's shape, mapped back
    per_level = [0] * first
    for lv, sm, (algorithm, iterations) in list(zip(ws.levels, model.scales, steps))[first:]:
        algorithm.check(lv)
        view = level_view(model.extractor, img, np.concatenate([s, t]),
                          sm.factor * model.view_diagonal / d0, model.channels)
        width = view.features.shape[1]
        a, n = _fit_level(lv, algorithm, iterations, view.features, view.view(s), clip, tol)
        b, m = _fit_level(lv, algorithm, iterations, model.extractor.mirror(view.features),
                          mirror_points(view.view(t), width), clip, tol)
        s, t = view.image(a), view.image(mirror_points(b, width))
        per_level.append(n + m)
    return (s + t) / 2, per_level, lv, view


def check_mirror(n_points: int) -> None:
    """Refuse a mirrored fit for another markup than iBUG's 68 points, the only one whose
    left-right symmetry is known (:data:`emoreact.pipeline.faces.MIRROR`).

    Raises
    ------
    ConfigError
    """
    if n_points != 68:
        raise ConfigError(f"[fit_aam] mirror_fit needs the iBUG 68-point markup, the model has "
                          f"{n_points} points")


def level_cost(model: AAM, level: int) -> LevelCost:
    """The sizes of level ``level`` that :func:`estimated_ms` reads."""
    sm = model.scales[level]
    t = sm.tables
    return LevelCost(D=sm.tex_mean.size, kg=sm.tex_modes.shape[1], n_p=sm.basis.shape[1],
                     F=(t["sdm_pixels"].size + (len(t["sdm_outer_w"]) if "sdm_outer_w" in t else 0))
                     * model.tex_channels if "sdm_pixels" in t else 0,
                     stages=len(t["sdm_r"]) if "sdm_r" in t else 0)


def estimated_ms(model: AAM, plan: list[dict], level_iterations: tuple) -> float:
    """A deterministic cost model of one fit, ms on one core: per level a fixed overhead (resize,
    projection, the feature image) plus ``n`` iterations of the algorithm's modelled cost
    (:meth:`FitAlgorithm.unit_ms`: a fixed Python/remap overhead and a term proportional to its
    floating-point work). The constants were measured on the development machine (see
    ``bench/bench_aam.py`` for real timings); they let the build choose the fitting plan by a
    time budget without making the stored model depend on wall-clock noise."""
    total = 0.0
    steps = plan_steps(plan, len(model.scales))
    for level, (sm, (algorithm, _), n) in enumerate(zip(model.scales, steps, level_iterations)):
        unit = algorithm.unit_ms(level_cost(model, level), n)
        # a feature image of the face-sized crop per level (about 2.3x the frame's area)
        feats = 0.0 if model.extractor.identity else \
            2.5e-6 * 2.3 * sm.frame.height * sm.frame.width * model.tex_channels
        total += 0.06 + feats + n * unit
    return total
