"""Procrustes shape statistics, to compare the generator's shapes with real landmark sets."""

from __future__ import annotations

import numpy as np

from ._shape import align_to, build_shape_modes

__all__ = ["shape_statistics"]


def shape_statistics(shapes: np.ndarray, reference: np.ndarray, n_modes: int = 8) -> dict:
    """Compare a set of 68-point shapes with a reference set in the reference's Procrustes frame.

    The reference set is aligned by generalised Procrustes analysis and its PCA is taken (no
    mirroring); ``shapes`` are similarity-aligned to the reference mean and projected on the same
    modes.

    Parameters
    ----------
    shapes : ndarray, shape (n, 68, 2)
        e.g. generator landmarks (pixels; any position, scale and rotation).
    reference : ndarray, shape (m, 68, 2)
        e.g. real landmarks.
    n_modes : int

    Returns
    -------
    dict
        ``mean_distance`` — RMS point distance between the two mean shapes (IOD units);
        ``mean_distance_by_group`` — the same per landmark group; ``reference_variance`` and
        ``variance`` — per-mode variance along the reference's first ``n_modes`` modes (IOD²);
        ``variance_ratio`` — their ratio; ``total_variance`` for both sets (sum over all
        coordinates).
    """
    ref = build_shape_modes(reference, n_modes=n_modes, mirror=False)
    mean, modes = ref["mean"], ref["modes"].reshape(n_modes, -1)
    ref_aligned = align_to(np.asarray(reference, float), mean)
    gen = align_to(np.asarray(shapes, float), mean)
    gmean = align_to(gen.mean(axis=0)[None], mean)[0]
    d = np.linalg.norm(gmean - mean, axis=1)
    groups = {"jaw": slice(0, 17), "brows": slice(17, 27), "nose": slice(27, 36),
              "eyes": slice(36, 48), "mouth": slice(48, 68)}
    var_g = ((gen - mean).reshape(len(gen), -1) @ modes.T).var(axis=0, ddof=1)
    var_r = ((ref_aligned - mean).reshape(len(ref_aligned), -1) @ modes.T).var(axis=0, ddof=1)
    return {
        "n_shapes": int(len(gen)),
        "n_reference": int(len(ref_aligned)),
        "mean_distance": float(np.sqrt((d ** 2).mean())),
        "mean_distance_by_group": {k: float(np.sqrt((d[v] ** 2).mean())) for k, v in groups.items()},
        "reference_variance": var_r.tolist(),
        "variance": var_g.tolist(),
        "variance_ratio": (var_g / var_r).tolist(),
        "total_variance": float(gen.reshape(len(gen), -1).var(axis=0, ddof=1).sum()),
        "reference_total_variance": float(ref_aligned.reshape(len(ref_aligned), -1)
                                          .var(axis=0, ddof=1).sum()),
    }
