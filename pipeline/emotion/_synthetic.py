"""A documented random *teacher* for tests and benchmarks: features with a known relation to level.

Each subject has an identity offset in feature space (as faces differ between people); each face
gets a latent level in [1, 5]; its features are ``identity + A · [ℓ, ℓ², nuisance] + noise``
with a fixed random mixing ``A`` — so the level is recoverable from the features by a small
network, but not exactly (identity and noise), as with real AAM features. Splits are
subject-disjoint (70/10/20 of the subjects).
"""

from __future__ import annotations

import numpy as np

__all__ = ["teacher_features"]


def teacher_features(n: int, n_features: int, rng: np.random.Generator, *, n_subjects: int = 20,
                     noise: float = 0.3, n_nuisance: int = 4) -> dict:
    """Synthetic ``features.h5`` arrays.

    Parameters
    ----------
    n : int
        Rows.
    n_features : int
        F.
    rng : numpy.random.Generator
    n_subjects : int
        >= 3 (one per split at least).
    noise : float
        Feature noise standard deviation (features have unit-order scale).
    n_nuisance : int
        Latent factors unrelated to the level (pose, lighting ...).

    Returns
    -------
    dict
        ``features`` (n, F) float32, ``level`` (n,) float32 in [1, 5], ``subject`` (n,) int32,
        ``split`` (n,) int8, ``detected``/``converged`` (n,) bool (all True), ``feature_names``
        list of F str.
    """
    subject = rng.integers(0, n_subjects, size=n).astype(np.int32)
    order = rng.permutation(n_subjects)
    n_tr, n_va = int(round(0.7 * n_subjects)), max(1, int(round(0.1 * n_subjects)))
    code = np.empty(n_subjects, dtype=np.int8)
    code[order[:n_tr]], code[order[n_tr:n_tr + n_va]], code[order[n_tr + n_va:]] = 0, 1, 2
    level = rng.uniform(1.0, 5.0, size=n)
    t = (level - 3.0) / 2.0
    latent = np.column_stack([t, t * t - 1 / 3, np.tanh(3 * t),
                              rng.standard_normal((n, n_nuisance))])
    A = rng.standard_normal((latent.shape[1], n_features)) / np.sqrt(latent.shape[1])
    identity = 0.5 * rng.standard_normal((n_subjects, n_features))
    X = latent @ A + identity[subject] + noise * rng.standard_normal((n, n_features))
    return {
        "features": X.astype(np.float32),
        "level": level.astype(np.float32),
        "subject": subject,
        "split": code[subject],
        "detected": np.ones(n, bool),
        "converged": np.ones(n, bool),
        "feature_names": [f"f{k:02d}" for k in range(n_features)],
    }
