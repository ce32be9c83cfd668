"""Fitter tables precomputed at build time and stored in ``aam.h5`` (``ScaleModel.tables``):
the warp Jacobian at the identity, the frame gradients of the texture model, project-out inverse
compositional's update matrix (Matthews & Baker 2004) and the warp-composition tables."""

from __future__ import annotations

import numpy as np

from ._model import ScaleModel
from ._warp import Frame, extend_frame_image

__all__ = ["composition_tables", "photometric_basis", "prepare_tables"]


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
    sm.tables.update(composition_tables(f.shape, triangles))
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


def composition_tables(s0: np.ndarray, triangles: np.ndarray) -> dict[str, np.ndarray]:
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
