"""The fitter's workspace: what fitting derives from a model, built once per model.

After Pinocchio's ``model`` / ``data`` split, an :class:`~._model.AAM` is the model (what is
stored in ``aam.h5``) and a :class:`FitWorkspace` the data the fitter computes from it: per level
contiguous float32 copies of the tables, the photometric basis, the shape-parameter limits and
the per-iteration operations (sampling, projection onto the shape model, warp composition) the
algorithms of :mod:`._algorithms` are made of. A workspace reads its model and never changes it;
it holds no per-fit state, so one workspace serves any number of fits.

:attr:`AAM.workspace <._model.AAM.workspace>` builds a model's workspace on first use; the build
makes its own for the steps before the model is complete (:func:`~._build.build_aam`).
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ._tables import photometric_basis

if TYPE_CHECKING:
    from ._model import AAM, ScaleModel

__all__ = ["FitWorkspace", "LevelWorkspace", "cascade_weights", "inv2"]


def inv2(A: np.ndarray) -> np.ndarray:
    """Inverse of a 2×2 matrix in closed form (``np.linalg.inv`` costs ~10 µs a call, and a fit
    inverts a similarity several times per iteration)."""
    (p, q), (r, u) = A
    det = p * u - q * r
    return np.array([[u, -q], [-r, p]]) / det


class LevelWorkspace:
    """One level of a :class:`FitWorkspace`: contiguous float32 tables and the per-iteration
    operations.

    Attributes
    ----------
    s0 : ndarray, shape (P, 2) float64
        The level's frame shape (mean shape in frame pixels).
    B : ndarray, shape (2P, n_p)
        Frame-shape basis (4 similarity directions + the shape modes).
    lim : ndarray, shape (ks,)
        One standard deviation of each shape parameter, ``sqrt(shape_var)``: ``project`` clips
        ``|b_s|`` to ``clip`` times it.
    R : ndarray, shape (n_p, D) float32 or None
        Project-out IC's update matrix (None in a regression-only model).
    gmean, gmodes : ndarray or None
        Frame gradients of the mean texture ``(D, 2)`` and of the modes ``(D, 2, kg)``.
    sdm_w : ndarray, shape (F, P) float32 or None
        Warp weights of the texture pixels the regression cascade reads (None without a cascade).
    sdm_r : tuple of ndarray, each (n_p, F C + 1) float32
        The cascade's regressors, stage by stage.
    """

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
        self.lim = np.sqrt(model.shape_var)
        self.tri = model.triangles
        self.W = np.ascontiguousarray(sm.frame.weights, dtype=np.float32)
        self.A0 = np.ascontiguousarray(sm.tex_mean, dtype=np.float32)
        self.A = np.ascontiguousarray(sm.tex_modes, dtype=np.float32)
        self.At = np.ascontiguousarray(self.A.T)
        # gradient tables are absent from models built for the regression cascade only
        self.R = np.ascontiguousarray(t["poic_r"], dtype=np.float32) if "poic_r" in t else None
        rep = np.repeat(np.arange(sm.frame.n_pixels), self.channels)
        self.dwx = np.ascontiguousarray(t["dwx"][rep], dtype=np.float32)
        self.dwy = np.ascontiguousarray(t["dwy"][rep], dtype=np.float32)
        self.gmean = (np.ascontiguousarray(t["grad_mean"], dtype=np.float32)
                      if "grad_mean" in t else None)
        self.gmodes = (np.ascontiguousarray(t["grad_modes"], dtype=np.float32)
                       if "grad_modes" in t else None)
        self.tri_inv = t["tri_inv"]
        self.vert_tri = t["vert_tri"]
        self.sdm_w: np.ndarray | None = None
        self.sdm_r: tuple[np.ndarray, ...] = ()
        if "sdm_pixels" in t and "sdm_r" in t:
            self.sdm_w = cascade_weights(sm, t["sdm_pixels"])
            self.sdm_r = tuple(np.ascontiguousarray(r, dtype=np.float32) for r in t["sdm_r"])
        self.s0m = self.s0.mean(0)
        self.s0c = self.s0 - self.s0m
        self.s0n = float((self.s0c ** 2).sum())
        # align's (a, b) = S s (one product): the centred frame shape and its 90° rotation, over
        # |s0c|²; they sum to zero over the points, so s need not be centred first
        self._ab = np.stack([self.s0c.ravel(),
                             np.column_stack([-self.s0c[:, 1], self.s0c[:, 0]]).ravel()]) / self.s0n
        self._to_b = self.Ps / self.sigma           # frame-pixel offset from s0 -> b_s
        self._from_b = self.Ps * self.sigma         # and back

    @cached_property
    def Ap(self) -> np.ndarray:
        """Orthonormal basis ``(D, kg + 2)`` of the photometric subspace project-out IC removes
        (:func:`photometric_basis`); made on first use: its QR is ~50 ms a level of a HOG model,
        and a regression-only plan never needs it."""
        return np.ascontiguousarray(photometric_basis(self.sm.tex_modes, self.sm.tex_mean),
                                    dtype=np.float32)

    @cached_property
    def Apt(self) -> np.ndarray:
        """``Ap.T`` ``(kg + 2, D)``, contiguous."""
        return np.ascontiguousarray(self.Ap.T)

    @property
    def has_gradients(self) -> bool:
        """Whether the gradient-based algorithms (project-out, alternating IC) can run here."""
        return self.R is not None and self.gmodes is not None

    @property
    def has_cascade(self) -> bool:
        """Whether the model has a regression cascade at this level."""
        return self.sdm_w is not None

    # shape bookkeeping ---------------------------------------------------------------------
    def align(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Similarity ``(A, t)`` taking the frame mean ``s0`` onto ``s``:
        ``s ≈ s0 A^T + t`` with ``A = [[a, -b], [b, a]]`` (closed-form least squares)."""
        a, b = (self._ab @ s.reshape(-1)).tolist()
        A = np.array([[a, -b], [b, a]])
        t = s.sum(axis=0) * (1.0 / s.shape[0]) - A @ self.s0m
        return A, t

    def project(self, s: np.ndarray, clip: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Closest model shape: similarity × (s0 + σ P_s b_s) with ``|b_s|`` clipped to ``clip``
        standard deviations (Equ. 1 in the frame). Returns ``(shape, b_s, A, t)``."""
        A, t = self.align(s)
        frame_s = (s - t) @ inv2(A).T
        b = (frame_s - self.s0).reshape(-1) @ self._to_b
        lim = clip * self.lim
        np.clip(b, -lim, lim, out=b)
        frame_s = self.s0 + (self._from_b @ b).reshape(self.P, 2)
        return frame_s @ A.T + t, b, A, t

    def sample(self, img: np.ndarray, s: np.ndarray, weights: np.ndarray | None = None
               ) -> np.ndarray:
        """Normalised texture (Equ. 2) of feature image ``img`` under shape ``s``: the frame's
        pixels (or those of ``weights``, ``(F, P)``) warped by bilinear remap, then zero mean
        and unit RMS, flattened pixel-major ``(F C,)`` float32."""
        W = self.W if weights is None else weights
        pts = W @ s.astype(np.float32)
        out = cv2.remap(img, pts[:, 0].reshape(1, -1), pts[:, 1].reshape(1, -1),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        g = out.reshape(-1)
        g = g - np.float32(g.sum() / g.size)
        return g / max(float(np.sqrt(np.dot(g, g) / g.size)), 1e-6)

    def compose(self, s: np.ndarray, dp: np.ndarray) -> np.ndarray:
        """Vertices of ``W(x; p) ∘ W(x; Δp)^{-1}``: current warp applied to ``s0 - BΔp``, each
        vertex by the area-weighted mean of its triangles' affine maps (Matthews & Baker 2004,
        §4.1.2)."""
        ds = (self.B @ dp).reshape(self.P, 2)
        tri = self.tri
        e1 = s[tri[:, 1]] - s[tri[:, 0]]
        e2 = s[tri[:, 2]] - s[tri[:, 0]]
        D1 = np.stack([e1, e2], axis=2)
        At = D1 @ self.tri_inv                                  # (T, 2, 2) linear part
        Av = (self.vert_tri @ At.reshape(-1, 4)).reshape(self.P, 2, 2)
        return s - np.einsum("pij,pj->pi", Av, ds)

    def residual(self, g: np.ndarray) -> float:
        """RMS of the part of normalised texture ``g`` the texture model does not explain."""
        return self.explain(g)[0]

    def explain(self, g: np.ndarray) -> tuple[float, np.ndarray]:
        """Texture residual and texture parameters ``b_g = P_g^T (g - g̃)`` (Equ. 3) of a
        normalised texture, with one product: the modes are orthonormal, so the unexplained
        energy is ``|e|² - |b_g|²`` (no reconstruction ``P_g b_g`` is formed)."""
        e = g - self.A0
        b = (self.At @ e).astype(np.float64)
        energy = float(np.dot(e.astype(np.float64), e)) - float(b @ b)
        return float(np.sqrt(max(energy, 0.0) / e.size)), b


def cascade_weights(sm: ScaleModel, pixels: np.ndarray) -> np.ndarray:
    """Warp weights ``(F, P)`` float32 of the frame pixels ``pixels`` the regression cascade
    reads: the frame pixels ``pixels`` (``tables["sdm_pixels"]``), then the points of the band
    outside the mesh (``tables["sdm_outer_w"]``, :func:`~._warp.outer_band`) if the model has
    them."""
    w = sm.frame.weights[pixels]
    if "sdm_outer_w" in sm.tables:
        w = np.concatenate([w, sm.tables["sdm_outer_w"]])
    return np.ascontiguousarray(w, dtype=np.float32)


class FitWorkspace:
    """Everything the fitter derives from one model, coarse to fine (see the module docstring).

    Parameters
    ----------
    model : AAM
        The model; its scales' tables are read as they are now (a model whose tables change
        afterwards needs a new workspace: :func:`~._build.build_aam` uses one of the model
        without its regression cascade while it trains the cascade, and the complete model's
        own, :attr:`AAM.workspace <._model.AAM.workspace>`, for the plan selection).

    Attributes
    ----------
    model : AAM
        The model this workspace belongs to.
    levels : tuple of LevelWorkspace
        One per scale, coarse to fine.
    """

    def __init__(self, model: AAM):
        self.model = model
        self.levels = tuple(LevelWorkspace(model, sm) for sm in model.scales)

    def __len__(self) -> int:
        return len(self.levels)

    @property
    def finest(self) -> LevelWorkspace:
        return self.levels[-1]
