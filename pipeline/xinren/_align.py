"""Similarity alignment of shapes to ``S0`` with the nose tip as the reference point.

The seed removes rigid head and shoulder motion by scaling and rotating every tracked shape onto
the initial shape ``S0`` "by singular value decomposition" (Sec. VII-A; Algorithm 2, line 4) and
uses feature point 3, the nose tip, as the alignment reference, whose deviation is then exactly
zero (Fig. 4). We read this as: translate so the nose tips coincide, then the least-squares
rotation and scale about the nose tip (orthogonal Procrustes / Umeyama, via the SVD of the 2x2
cross-covariance, reflection excluded).
"""

from __future__ import annotations

import numpy as np

__all__ = ["align_to"]


def align_to(shapes: np.ndarray, reference: np.ndarray, ref_point: int) -> np.ndarray:
    """Align each shape to ``reference`` by a similarity transform fixing ``ref_point``.

    Parameters
    ----------
    shapes : ndarray, shape (N, P, 2) or (P, 2)
    reference : ndarray, shape (P, 2)
    ref_point : int
        Index of the point mapped exactly onto the reference (the nose tip).

    Returns
    -------
    ndarray, same shape as ``shapes``
        ``s R (x - x_ref) + y_ref`` with the least-squares scale ``s`` and rotation ``R``.
    """
    x = np.asarray(shapes, dtype=float)
    single = x.ndim == 2
    if single:
        x = x[None]
    y = np.asarray(reference, dtype=float)
    xc = x - x[:, ref_point: ref_point + 1, :]
    yc = y - y[ref_point]
    m = np.einsum("npi,pj->nij", xc, yc)  # sum_p x_p y_p^T, (N, 2, 2)
    u, sig, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", u, vt)))
    d[d == 0] = 1.0
    corr = np.ones((x.shape[0], 2))
    corr[:, 1] = d
    # R^T = U diag(1, d) V^T so that x R^T ~ y; scale from the trace of the rotated covariance
    rt = np.einsum("nij,nj,njk->nik", u, corr, vt)
    var = np.einsum("npi,npi->n", xc, xc)
    scale = np.einsum("nj,nj->n", sig, corr) / np.maximum(var, 1e-12)
    out = scale[:, None, None] * np.einsum("npi,nij->npj", xc, rt) + y[ref_point]
    return out[0] if single else out
