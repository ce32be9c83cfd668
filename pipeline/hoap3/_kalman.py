"""Kalman filter and Rauch-Tung-Striebel smoother for the teacher's 3-D tag tracks (seed §6.A)."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, InputError

__all__ = ["kalman_tags"]


def _model(kind: str, dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition F and process covariance Q of a 1-D constant-velocity ("cv": white acceleration)
    or constant-acceleration ("ca": white jerk) model with spectral density ``q``."""
    if kind == "cv":
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    elif kind == "ca":
        F = np.array([[1.0, dt, dt**2 / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        Q = q * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6],
                          [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                          [dt**3 / 6, dt**2 / 2, dt]])
    else:
        raise ConfigError(f"[trajectory] kalman_model must be 'cv' or 'ca', got {kind!r}")
    return F, Q


def kalman_tags(t: np.ndarray, z: np.ndarray, *, model: str = "cv", process_noise: float = 1.0,
                measurement_noise: float = 0.01, smoother: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
    """Filter (and optionally RTS-smooth) many independent 1-D position tracks at once.

    Every coordinate of every tag is one track with the same kinematic model; missing samples
    (NaN: dropped frames or occluded tags) skip the update, so the filter predicts through gaps.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Frame times, s, strictly increasing (uneven spacing allowed).
    z : ndarray, shape (T, ...)
        Measured positions, m; NaN where missing. Trailing axes are flattened to tracks.
    model : {"cv", "ca"}
        Constant velocity or constant acceleration.
    process_noise : float
        Spectral density of the white acceleration (cv, m²/s³) or jerk (ca, m²/s⁵).
    measurement_noise : float
        Standard deviation of a measurement, m.
    smoother : bool
        Run the Rauch-Tung-Striebel backward pass (offline: uses the whole demonstration).

    Returns
    -------
    pos, vel : ndarray, shape like ``z``
        Estimated position (m) and velocity (m/s) of every track at every frame.
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    if t.ndim != 1 or z.shape[0] != t.shape[0] or t.size < 2:
        raise InputError("tag tracks: need at least 2 frames and one time per frame")
    if np.any(~np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError("tag tracks: frame times must be finite and strictly increasing")
    if process_noise <= 0 or measurement_noise <= 0:
        raise ConfigError("[trajectory] kalman_process_noise and kalman_measurement_noise must be > 0")
    shape = z.shape
    Z = z.reshape(shape[0], -1)
    T, m = Z.shape
    valid = np.isfinite(Z)
    if not valid.any(axis=0).all():
        raise InputError("tag tracks: a tag coordinate has no valid sample at all")
    ns = 2 if model == "cv" else 3
    _model(model, 1.0, 1.0)  # validates the name early
    r = measurement_noise**2

    x = np.zeros((m, ns))
    P = np.zeros((m, ns, ns))
    first = np.argmax(valid, axis=0)
    x[:, 0] = Z[first, np.arange(m)]
    # Large prior on the derivatives; the position prior is one measurement.
    P[:, 0, 0] = r
    for k in range(1, ns):
        P[:, k, k] = 1e2
    xs_f = np.zeros((T, m, ns))
    Ps_f = np.zeros((T, m, ns, ns))
    xs_p = np.zeros((T, m, ns))
    Ps_p = np.zeros((T, m, ns, ns))
    Fs = np.zeros((T, ns, ns))
    for k in range(T):
        if k > 0:
            F, Q = _model(model, t[k] - t[k - 1], process_noise)
            Fs[k] = F
            x = x @ F.T
            P = F @ P @ F.T + Q
        started = k >= first  # before a track's first sample it simply holds that sample
        xs_p[k], Ps_p[k] = x, P
        obs = valid[k] & started
        if obs.any():
            S = P[obs, 0, 0] + r
            K = P[obs, :, 0] / S[:, None]
            innov = Z[k, obs] - x[obs, 0]
            x[obs] = x[obs] + K * innov[:, None]
            P[obs] = P[obs] - K[:, :, None] * P[obs, 0, :][:, None, :]
        xs_f[k], Ps_f[k] = x, P
    if smoother:
        xs = xs_f.copy()
        for k in range(T - 2, -1, -1):
            F = Fs[k + 1]
            # C = P_f F^T P_pred^-1, batched over tracks
            PfFt = Ps_f[k] @ F.T
            C = np.linalg.solve(Ps_p[k + 1].transpose(0, 2, 1), PfFt.transpose(0, 2, 1)).transpose(0, 2, 1)
            xs[k] = xs_f[k] + np.einsum("mij,mj->mi", C, xs[k + 1] - xs_p[k + 1])
    else:
        xs = xs_f
    pos = xs[:, :, 0].reshape(shape)
    vel = xs[:, :, 1].reshape(shape)
    return pos, vel
