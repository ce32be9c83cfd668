"""Fitting an AAM to an image: project-out inverse compositional (Matthews & Baker 2004),
alternating inverse compositional (Tzimiropoulos & Pantic; appearance-adapted Jacobian), and a
cascade of linear regressors on the shape-normalised texture (Cootes' linear update
``δp = R δg``, learned in stages as in supervised descent), run coarse to fine.

Conventions. At each level the image is resized so the face roughly matches that level's frame;
the state is the landmark set in that image, projected after every update onto the shape model
(a similarity times ``s0 + σ P_s b_s``, ``|b_s|`` clipped to ``shape_clip`` standard deviations).
Gradient-based updates ``Δp`` live in the frame basis ``B`` (4 similarity directions + the shape
modes) and are composed as ``W(x; p) ∘ W(x; Δp)^{-1}``: the frame vertices ``s0 - BΔp`` are sent
through the current piecewise-affine warp, each vertex by the area-weighted mean of the affine
maps of its triangles (Matthews & Baker 2004, §4.1.2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ConfigError, InputError
from ._appearance import FeatureImage
from ._model import AAM, ScaleModel, normalise_texture
from ._warp import Frame, extend_frame_image

__all__ = ["ALGORITHMS", "FitResult", "estimated_ms", "feature_view", "fit_aam", "prepare_image",
           "prepare_tables", "texture_residual"]

ALGORITHMS = ("poic", "aic", "sdm", "sdm+poic")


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
        Iterations per level, coarse to fine.
    """

    landmarks: np.ndarray
    b_s: np.ndarray
    c: np.ndarray
    residual: float
    converged: bool
    iterations: int
    time_ms: float = 0.0
    level_iterations: tuple = ()


# ------------------------------------------------------------------------------ build tables


def _frame_gradient(frame: Frame, tex: np.ndarray, channels: int) -> np.ndarray:
    """Image gradient (d/dx, d/dy) of a frame texture at its mesh pixels, ``(D, 2)``."""
    img = frame.to_image(tex.reshape(frame.n_pixels, channels).astype(np.float64))
    img = extend_frame_image(img, frame.mask)
    gy, gx = np.gradient(img, axis=(0, 1))
    gx = gx.reshape(frame.height * frame.width, channels)[frame.pixels]
    gy = gy.reshape(frame.height * frame.width, channels)[frame.pixels]
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def photometric_basis(modes: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Orthonormal basis ``(D, kg + 2)`` of span(P_g, g̃, 1): the texture changes a warp update
    should not try to explain (appearance, gain, bias; Matthews & Baker's linear photometric
    variation)."""
    D = mean.size
    M = np.concatenate([modes.astype(np.float64), mean.astype(np.float64)[:, None],
                        np.ones((D, 1))], axis=1)
    q, r = np.linalg.qr(M)
    keep = np.abs(np.diag(r)) > 1e-8 * max(1.0, np.abs(np.diag(r)).max())
    return q[:, keep]


def prepare_tables(sm: ScaleModel, channels: int, triangles: np.ndarray, *,
                   gradients: bool = True) -> None:
    """Precompute the gradient-fitter tables of one level into ``sm.tables``; ``channels`` is
    the texture's values per pixel. Without ``gradients`` (a regression-only model) only the
    composition tables are made: the gradient tables are the bulk of a feature model's size.

    ``dwx, dwy`` (N, n_p): Jacobian of the warp at the identity, ``Σ_v bary_v B_v``.
    ``grad_mean`` (D, 2), ``grad_modes`` (D, 2, kg): frame gradients of ``g̃`` and each mode.
    ``poic_r`` (n_p, D): ``H^{-1} SD_po^T`` of project-out IC, SD projected out of the
    appearance subspace span(P_g) plus the gain and bias directions (g̃ and 1) that the
    per-iteration normalisation (Equ. 2) removes from the error.
    ``tri_inv`` (T, 2, 2), ``vert_tri`` (P, T): composition tables (area weights).
    """
    f = sm.frame
    B = sm.basis
    bx, by = B[0::2], B[1::2]                                     # (P, n_p)
    dwx = f.weights.astype(np.float64) @ bx                       # (N, n_p)
    dwy = f.weights.astype(np.float64) @ by
    sm.tables.update(_composition_tables(f.shape, triangles))
    sm.tables.update({"dwx": dwx.astype(np.float32), "dwy": dwy.astype(np.float32)})
    if not gradients:
        return
    g_mean = _frame_gradient(f, sm.tex_mean, channels)            # (D, 2)
    kg = sm.tex_modes.shape[1]
    g_modes = np.empty((g_mean.shape[0], 2, kg), dtype=np.float32)
    for j in range(kg):
        g_modes[:, :, j] = _frame_gradient(f, sm.tex_modes[:, j], channels)
    rep = np.repeat(np.arange(f.n_pixels), channels)              # pixel of each texture row
    sd = g_mean[:, :1] * dwx[rep] + g_mean[:, 1:] * dwy[rep]       # (D, n_p)
    A = photometric_basis(sm.tex_modes, sm.tex_mean)
    sd_po = sd - A @ (A.T @ sd)
    H = sd_po.T @ sd_po
    R = np.linalg.solve(H + 1e-8 * np.trace(H) * np.eye(H.shape[0]), sd_po.T)
    sm.tables.update({
        "grad_mean": g_mean.astype(np.float32), "grad_modes": g_modes,
        "poic_r": R.astype(np.float32),
    })


def _composition_tables(s0: np.ndarray, triangles: np.ndarray) -> dict[str, np.ndarray]:
    """``tri_inv`` (T, 2, 2) and ``vert_tri`` (P, T): the inverse edge matrices of the frame's
    triangles and each vertex's area weights over its triangles (warp composition)."""
    e1 = s0[triangles[:, 1]] - s0[triangles[:, 0]]
    e2 = s0[triangles[:, 2]] - s0[triangles[:, 0]]
    D0 = np.stack([e1, e2], axis=2)                               # columns are edges
    area = 0.5 * np.abs(np.linalg.det(D0))
    safe = np.where(area[:, None, None] > 1e-9, D0, np.eye(2))
    vt = np.zeros((s0.shape[0], triangles.shape[0]))
    for k in range(3):
        vt[triangles[:, k], np.arange(triangles.shape[0])] = area
    vt /= np.maximum(vt.sum(axis=1, keepdims=True), 1e-12)
    return {"tri_inv": np.linalg.inv(safe), "vert_tri": vt.astype(np.float64)}


# ------------------------------------------------------------------------------ runtime level


def _inv2(A: np.ndarray) -> np.ndarray:
    """Inverse of a 2×2 matrix in closed form (``np.linalg.inv`` costs ~10 µs a call, and a fit
    inverts a similarity several times per iteration)."""
    (p, q), (r, u) = A
    det = p * u - q * r
    return np.array([[u, -q], [-r, p]]) / det


class _Level:
    """Runtime view of one level: contiguous float32 arrays and the per-iteration operations."""

    def __init__(self, model: AAM, sm: ScaleModel):
        t = sm.tables
        self.sm = sm
        self.frame = sm.frame
        self.channels = model.tex_channels
        self.s0 = sm.frame.shape.astype(np.float64)
        self.P = self.s0.shape[0]
        self.B = sm.basis.astype(np.float64)
        self.Ps = model.shape_modes.astype(np.float64)
        self.sigma = sm.sigma
        self.lim = None
        self.tri = model.triangles
        self.W = np.ascontiguousarray(sm.frame.weights, dtype=np.float32)
        self.A0 = np.ascontiguousarray(sm.tex_mean, dtype=np.float32)
        self.A = np.ascontiguousarray(sm.tex_modes, dtype=np.float32)
        self.At = np.ascontiguousarray(self.A.T)
        self.Ap = np.ascontiguousarray(photometric_basis(sm.tex_modes, sm.tex_mean), dtype=np.float32)
        self.Apt = np.ascontiguousarray(self.Ap.T)
        # gradient tables are absent from models built for the regression cascade only
        self.R = np.ascontiguousarray(t["poic_r"], dtype=np.float32) if "poic_r" in t else None
        rep = np.repeat(np.arange(sm.frame.n_pixels), self.channels)
        self.dwx = np.ascontiguousarray(t["dwx"][rep], dtype=np.float32)
        self.dwy = np.ascontiguousarray(t["dwy"][rep], dtype=np.float32)
        self.gmean = np.ascontiguousarray(t["grad_mean"], dtype=np.float32) if "grad_mean" in t else None
        self.gmodes = np.ascontiguousarray(t["grad_modes"], dtype=np.float32) if "grad_modes" in t else None
        self.tri_inv = t["tri_inv"]
        self.vert_tri = t["vert_tri"]
        self.sdm_w = None
        if "sdm_pixels" in t:
            self.sdm_w = np.ascontiguousarray(sm.frame.weights[t["sdm_pixels"]], dtype=np.float32)
            self.sdm_r = [np.ascontiguousarray(r, dtype=np.float32) for r in t["sdm_r"]]
        self.s0m = self.s0.mean(0)
        self.s0c = self.s0 - self.s0m
        self.s0n = float((self.s0c ** 2).sum())

    # shape bookkeeping ---------------------------------------------------------------------
    def align(self, s: np.ndarray) -> tuple[float, float, np.ndarray]:
        """Similarity (a, b, t) taking the frame mean ``s0`` onto ``s``: ``s ≈ [[a,-b],[b,a]] s0 + t``."""
        mu = s.sum(axis=0) * (1.0 / s.shape[0])
        d = s - mu
        a = float((self.s0c * d).sum()) / self.s0n
        b = float((self.s0c[:, 0] * d[:, 1] - self.s0c[:, 1] * d[:, 0]).sum()) / self.s0n
        A = np.array([[a, -b], [b, a]])
        t = mu - A @ self.s0m
        return A, t

    def project(self, s: np.ndarray, clip: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Closest model shape: similarity × (s0 + σ P_s b_s) with clipped ``b_s``."""
        A, t = self.align(s)
        Ai = _inv2(A)
        frame_s = (s - t) @ Ai.T
        b = ((frame_s - self.s0).ravel() @ self.Ps) / self.sigma
        if self.lim is not None:
            lim = clip * self.lim
            b = np.clip(b, -lim, lim)
        frame_s = self.s0 + (self.Ps @ (b * self.sigma)).reshape(self.P, 2)
        return frame_s @ A.T + t, b, A, t

    def sample(self, img: np.ndarray, s: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        W = self.W if weights is None else weights
        pts = W @ s.astype(np.float32)
        out = cv2.remap(img, pts[:, 0].reshape(1, -1), pts[:, 1].reshape(1, -1),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        g = out.reshape(-1)
        g = g - np.float32(g.sum() / g.size)
        return g / max(float(np.sqrt(np.dot(g, g) / g.size)), 1e-6)

    def compose(self, s: np.ndarray, dp: np.ndarray) -> np.ndarray:
        """Vertices of ``W(x; p) ∘ W(x; Δp)^{-1}``: current warp applied to ``s0 - BΔp``."""
        ds = (self.B @ dp).reshape(self.P, 2)
        tri = self.tri
        e1 = s[tri[:, 1]] - s[tri[:, 0]]
        e2 = s[tri[:, 2]] - s[tri[:, 0]]
        D1 = np.stack([e1, e2], axis=2)
        At = D1 @ self.tri_inv                                  # (T, 2, 2) linear part
        Av = (self.vert_tri @ At.reshape(-1, 4)).reshape(self.P, 2, 2)
        return s - np.einsum("pij,pj->pi", Av, ds)

    def residual(self, g: np.ndarray) -> float:
        return self.explain(g)[0]

    def explain(self, g: np.ndarray) -> tuple[float, np.ndarray]:
        """Texture residual and texture parameters ``b_g = P_g^T (g - g̃)`` (Equ. 3) of a
        normalised texture, with one product: the modes are orthonormal, so the unexplained
        energy is ``|e|² - |b_g|²`` (no reconstruction ``P_g b_g`` is formed)."""
        e = g - self.A0
        b = (self.At @ e).astype(np.float64)
        energy = float(np.dot(e.astype(np.float64), e)) - float(b @ b)
        return float(np.sqrt(max(energy, 0.0) / e.size)), b

    # algorithms ------------------------------------------------------------------------------
    def poic(self, img, s, iters, clip, tol):
        n = 0
        for n in range(1, iters + 1):
            g = self.sample(img, s)
            dp = self.R @ (g - self.A0)
            new, *_ = self.project(self.compose(s, dp.astype(np.float64)), clip)
            step = float(np.abs(new - s).max())
            s = new
            if step < tol:
                break
        return s, n

    def aic(self, img, s, iters, clip, tol):
        n = 0
        for n in range(1, iters + 1):
            g = self.sample(img, s)
            e = g - self.A0
            c = self.At @ e
            grad = self.gmean + self.gmodes @ c                   # (D, 2)
            sd = grad[:, :1] * self.dwx + grad[:, 1:] * self.dwy  # (D, n_p)
            sd_po = sd - self.Ap @ (self.Apt @ sd)
            H = (sd_po.T @ sd_po).astype(np.float64)
            rhs = (sd_po.T @ e).astype(np.float64)
            dp = np.linalg.solve(H + 1e-6 * np.trace(H) / H.shape[0] * np.eye(H.shape[0]), rhs)
            new, *_ = self.project(self.compose(s, dp), clip)
            step = float(np.abs(new - s).max())
            s = new
            if step < tol:
                break
        return s, n

    def sdm_step(self, img, s, R):
        A, t = self.align(s)
        g = self.sample(img, s, self.sdm_w)
        dp = R[:, :-1] @ g + R[:, -1]
        frame_s = (s - t) @ _inv2(A).T + (self.B @ dp.astype(np.float64)).reshape(self.P, 2)
        return frame_s @ A.T + t

    def sdm(self, img, s, clip, stages=None):
        if self.sdm_w is None:
            raise ConfigError("this AAM has no regression cascade (built without 'sdm' candidates)")
        rs = self.sdm_r if stages is None else self.sdm_r[:stages]
        for R in rs:
            s, *_ = self.project(self.sdm_step(img, s, R), clip)
        return s, len(rs)

    def run(self, algorithm: str, img, s, iters, clip, tol):
        if algorithm in ("poic", "aic", "sdm+poic") and (self.R is None or self.gmodes is None):
            raise ConfigError(f"this AAM has no gradient tables for {algorithm!r} (built with "
                              "candidates = [\"sdm\"] only)")
        if algorithm == "poic":
            return self.poic(img, s, iters, clip, tol)
        if algorithm == "aic":
            return self.aic(img, s, iters, clip, tol)
        if algorithm == "sdm":
            return self.sdm(img, s, clip)
        if algorithm == "sdm+poic":
            s, n1 = self.sdm(img, s, clip)
            s, n2 = self.poic(img, s, iters, clip, tol)
            return s, n1 + n2
        raise ConfigError(f"unknown AAM fitting algorithm {algorithm!r} (known: {', '.join(ALGORITHMS)})")


def runtime_levels(model: AAM) -> list[_Level]:
    """Cached runtime views of a model's levels (rebuilt when the tables change)."""
    key = tuple(id(sm.tables.get("poic_r")) for sm in model.scales) + tuple(
        id(sm.tables.get("sdm_r")) for sm in model.scales)
    cache = getattr(model, "_runtime", None)
    if cache is None or cache[0] != key:
        levels = [_Level(model, sm) for sm in model.scales]
        for lv in levels:
            lv.lim = np.sqrt(model.shape_var)
        cache = (key, levels)
        model._runtime = cache  # type: ignore[attr-defined]
    return cache[1]


# ------------------------------------------------------------------------------------ helpers


def prepare_image(image: np.ndarray, channels: int) -> np.ndarray:
    """The image as float32 with the model's channel count (BGR→grey or grey→3 copies)."""
    img = np.asarray(image)
    if img.ndim == 3 and channels == 1:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif img.ndim == 2 and channels == 3:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    return np.ascontiguousarray(img, dtype=np.float32)


def level_image(img: np.ndarray, k: float) -> tuple[np.ndarray, float, float]:
    """``img`` resized by ``k`` (area-averaged) when the face is larger than the frame.

    Returns the image and the x/y maps ``x' = (x + 0.5) kx - 0.5``; faces smaller than the frame
    are sampled bilinearly from the unresized image (k = 1), in training and in fitting alike.
    """
    if k >= 0.9:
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
    lo, hi = s.min(axis=0), s.max(axis=0)
    pad = VIEW_MARGIN * float(np.hypot(*(hi - lo))) + 6.0
    x0, y0 = (int(max(0, np.floor(v - pad))) for v in lo)
    x1, y1 = int(min(w, np.ceil(hi[0] + pad) + 1)), int(min(h, np.ceil(hi[1] + pad) + 1))
    if x1 - x0 < 8 or y1 - y0 < 8:                       # shape outside the image: whole image
        x0, y0, x1, y1 = 0, 0, w, h
    return extractor(im[y0:y1, x0:x1]), np.array([x0, y0], dtype=np.float64)


def _to_level(s: np.ndarray, kx: float, ky: float) -> np.ndarray:
    return (s + 0.5) * np.array([kx, ky]) - 0.5


def _from_level(s: np.ndarray, kx: float, ky: float) -> np.ndarray:
    return (s + 0.5) / np.array([kx, ky]) - 0.5


def shape_diagonal(s: np.ndarray) -> float:
    ext = s.max(axis=0) - s.min(axis=0)
    return float(np.hypot(*ext))


def _plausible_step(before: np.ndarray, after: np.ndarray, max_scale: float = 1.5,
                    max_shift: float = 0.5) -> bool:
    """Divergence guard for one level: the fitted shape must be finite, keep its size within a
    factor ``max_scale`` and move its centroid by at most ``max_shift`` of its size."""
    if not np.isfinite(after).all():
        return False
    d0, d1 = shape_diagonal(before), shape_diagonal(after)
    if not (d0 / max_scale <= d1 <= d0 * max_scale):
        return False
    return float(np.linalg.norm(after.mean(0) - before.mean(0))) <= max_shift * d0


def texture_residual(model: AAM, image: np.ndarray, landmarks: np.ndarray) -> float:
    """Texture residual (the fit-quality score) of ``landmarks`` on ``image`` at the finest level."""
    lv = runtime_levels(model)[-1]
    img = prepare_image(image, model.channels)
    k = model.scales[-1].factor * model.view_diagonal / max(shape_diagonal(landmarks), 1e-6)
    im, kx, ky = level_image(img, k)
    sl = _to_level(np.asarray(landmarks, np.float64), kx, ky)
    fim, origin = feature_view(model.extractor, im, sl)
    return lv.residual(lv.sample(fim, sl - origin))


def fit_aam(model: AAM, image: np.ndarray, init_shape: np.ndarray, *,
            plan: list[dict] | None = None, clip: float | None = None,
            tol: float | None = None) -> FitResult:
    """Fit ``model`` to ``image`` from ``init_shape``, coarse to fine.

    Parameters
    ----------
    model : AAM
    image : ndarray, shape (H, W) or (H, W, 3) uint8/float
        Grey (or BGR, converted to the model's channels).
    init_shape : ndarray, shape (P, 2)
        Starting landmarks in image pixels (e.g. :func:`init_shape_from_box`).
    plan : list of dict, optional
        Per level ``{"algorithm", "iterations"}``; default ``model.plan`` (chosen at build time by
        measurement).
    clip : float, optional
        Shape-parameter limit in standard deviations (default ``model.meta["shape_clip"]``).
    tol : float, optional
        Convergence test: stop a level when no landmark moves more than ``tol`` frame pixels.

    Returns
    -------
    FitResult
    """
    t0 = time.perf_counter()
    plan = plan or model.plan
    if len(plan) != len(model.scales):
        raise ConfigError(f"fit plan has {len(plan)} steps but the model has {len(model.scales)} scales")
    clip = float(model.meta.get("shape_clip", 3.0) if clip is None else clip)
    tol = float(model.meta.get("tolerance", 0.05) if tol is None else tol)
    levels = runtime_levels(model)
    img = prepare_image(image, model.channels)
    s = np.asarray(init_shape, dtype=np.float64)
    if not np.all(np.isfinite(s)):
        raise InputError("fit_aam: init_shape contains NaN or inf")
    d0 = max(shape_diagonal(s), 1e-6)
    per_level = []
    extractor = model.extractor
    for lv, sm, step in zip(levels, model.scales, plan):
        im, kx, ky = level_image(img, sm.factor * model.view_diagonal / d0)
        s_lv = _to_level(s, kx, ky)
        fim, origin = feature_view(extractor, im, s_lv)
        s_in, _, _, _ = lv.project(s_lv - origin, clip)
        sl, n = lv.run(step["algorithm"], fim, s_in, int(step.get("iterations", 10)), clip, tol)
        if not _plausible_step(s_in, sl):
            sl = s_in                     # a diverged level is undone rather than passed on
        per_level.append(int(n))
        s = _from_level(sl + origin, kx, ky)
    residual, b_g = lv.explain(lv.sample(fim, sl))
    b_s, _, _ = model.shape_params(s, clip=clip)
    c = model.appearance_params(b_s, b_g)
    return FitResult(landmarks=s.astype(np.float32), b_s=b_s.astype(np.float32),
                     c=c.astype(np.float32), residual=residual,
                     converged=bool(residual <= model.residual_threshold),
                     iterations=int(sum(per_level)), time_ms=(time.perf_counter() - t0) * 1e3,
                     level_iterations=tuple(per_level))


def estimated_ms(model: AAM, plan: list[dict], level_iterations: tuple) -> float:
    """A deterministic cost model of one fit, ms on one core: per level a fixed overhead (resize,
    projection) plus, per iteration, a fixed Python/remap overhead and a term proportional to the
    floating-point work of the algorithm. The constants were measured on the development machine
    (see ``bench/bench_aam.py`` for real timings); they let the build choose the fitting plan by a
    time budget without making the stored model depend on wall-clock noise."""
    total = 0.0
    for sm, step, n in zip(model.scales, plan, level_iterations):
        D = sm.tex_mean.size
        kg = sm.tex_modes.shape[1]
        n_p = sm.basis.shape[1]
        F = sm.tables["sdm_pixels"].size * model.tex_channels if "sdm_pixels" in sm.tables else 0
        poic = 0.10 + 1.3e-5 * D
        aic = 0.23 + 7.2e-8 * (2 * D * n_p * kg + 4 * D * kg + 2 * D * n_p * n_p)
        sdm = 0.14 + 2e-8 * F * n_p
        a = step["algorithm"]
        if a == "sdm+poic":
            k = len(sm.tables.get("sdm_r", ()))
            unit = (k * sdm + max(n - k, 0) * poic) / max(n, 1)
        else:
            unit = {"poic": poic, "aic": aic, "sdm": sdm}[a]
        # a feature image of the face-sized crop per level (about 2.3x the frame's area)
        feats = 0.0 if model.extractor.identity else \
            2.5e-6 * 2.3 * sm.frame.height * sm.frame.width * model.tex_channels
        total += 0.06 + feats + n * unit
    return total
