"""Causal temporal smoothing of the per-frame emotion level.

The network reads each frame on its own, so its level jitters and a single badly fitted frame can
jump by a whole level. Seed 000 names Kalman filtering as the classic way to track facial features
(§1, ref. [10]) and smooths its teacher demonstrations with a Kalman filter (§4); here the same
idea is applied to the level itself so that one bad frame does not start or flip a gesture.

Both filters are causal (frame t uses frames <= t only), as a robot reacting live would have to
be; the lag this costs is measured by ``bench/bench_react.py``. A NaN input means "no face in this
frame": the filter predicts without a measurement and *holds* the level (its velocity is zeroed,
so a long gap does not extrapolate a trend into nonsense), while its uncertainty grows so the first
frames after the gap are trusted more.
"""

from __future__ import annotations

import math

import numpy as np

from ..emotion._network import LEVEL_MAX, LEVEL_MIN  # the network's scale: one definition
from ..errors import ConfigError, InputError
from ._settings import SMOOTHERS, ReactSettings

__all__ = ["SMOOTHERS", "kalman_level", "exponential_level", "smooth_level"]


def _check(raw: np.ndarray, fps: float) -> np.ndarray:
    z = np.asarray(raw, dtype=np.float64)
    if z.ndim != 1:
        raise InputError(f"level trace must be 1-D (n_frames,), got shape {z.shape}")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"frame rate must be > 0, got {fps}")
    if np.isinf(z).any():
        raise InputError("level trace holds infinite values (NaN is the only 'no face' marker)")
    return z


def kalman_level(raw: np.ndarray, fps: float, q: float = 2.0, r: float = 0.25,
                 gate: float = 3.0, max_rejects: int = 4) -> np.ndarray:
    """Constant-velocity Kalman filter of the level with innovation gating.

    State ``x = (level, d level/dt)``; transition ``F = [[1, dt], [0, 1]]``; process noise of a
    white-noise acceleration of spectral density ``q``,
    ``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``; measurement ``z = level + v``, ``v ~ N(0, r^2)``.
    A measurement whose innovation exceeds ``gate`` standard deviations (``y^2 > gate^2 S``) is
    treated as an outlier and skipped (prediction only) — unless ``max_rejects`` measurements in a
    row were already skipped, in which case the level really changed and it is accepted.

    Parameters
    ----------
    raw : ndarray, shape (n_frames,)
        Network level per frame, 1..5; NaN where no face was found.
    fps : float
        Frame rate (dt = 1 / fps).
    q : float
        Process-noise spectral density, level^2 / s^3: larger follows faster, smooths less.
    r : float
        Measurement standard deviation, levels.
    gate : float
        Outlier gate in innovation standard deviations; ``inf`` disables gating.
    max_rejects : int
        Consecutive outliers after which a measurement is accepted anyway.

    Returns
    -------
    ndarray, shape (n_frames,), float64
        Filtered level clipped to [1, 5]; NaN before the first face.
    """
    z = _check(raw, fps)
    if q <= 0 or r <= 0 or not gate > 0 or max_rejects < 0:
        raise ConfigError(f"kalman smoothing needs q > 0, r > 0, gate > 0, max_rejects >= 0 "
                          f"(got q={q}, r={r}, gate={gate}, max_rejects={max_rejects})")
    dt = 1.0 / fps
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
    R = r * r
    out = np.full(z.shape, np.nan)
    x: np.ndarray | None = None
    P = np.zeros((2, 2))
    rejects = 0
    for t, zt in enumerate(z):
        if x is None:
            if np.isfinite(zt):
                x = np.array([zt, 0.0])
                P = np.diag([R, 1.0])  # velocity unknown: about one level per second
                out[t] = np.clip(zt, LEVEL_MIN, LEVEL_MAX)
            continue
        if not np.isfinite(zt):
            # no face: hold the level (no trend extrapolation), let the uncertainty grow
            x = np.array([x[0], 0.0])
            P = F @ P @ F.T + Q
            out[t] = np.clip(x[0], LEVEL_MIN, LEVEL_MAX)
            continue
        xp = F @ x
        Pp = F @ P @ F.T + Q
        y = zt - xp[0]
        S = Pp[0, 0] + R
        if y * y > gate * gate * S and rejects < max_rejects:
            rejects += 1
            x, P = xp, Pp
        else:
            rejects = 0
            K = Pp[:, 0] / S
            x = xp + K * y
            P = Pp - np.outer(K, Pp[0, :])
        # the level lives in [1, 5]; keep the state there so a clipped output cannot run away
        if x[0] < LEVEL_MIN or x[0] > LEVEL_MAX:
            x = np.array([np.clip(x[0], LEVEL_MIN, LEVEL_MAX), 0.0])
        out[t] = x[0]
    return out


def exponential_level(raw: np.ndarray, fps: float, tau: float = 0.3) -> np.ndarray:
    """First-order exponential filter ``y_t = y_{t-1} + a (z_t - y_{t-1})``, ``a = 1 - exp(-dt/tau)``.

    Parameters
    ----------
    raw : ndarray, shape (n_frames,)
        Level per frame; NaN where no face (the output holds).
    fps : float
    tau : float
        Time constant, s (the frame-rate-independent form of the usual smoothing factor).

    Returns
    -------
    ndarray, shape (n_frames,), float64
        NaN before the first face.
    """
    z = _check(raw, fps)
    if not tau > 0:
        raise ConfigError(f"exponential smoothing needs tau > 0 s, got {tau}")
    a = 1.0 - math.exp(-1.0 / (fps * tau))
    out = np.full(z.shape, np.nan)
    y = math.nan
    for t, zt in enumerate(z):
        if np.isfinite(zt):
            y = zt if math.isnan(y) else y + a * (zt - y)
        out[t] = y
    return np.clip(out, LEVEL_MIN, LEVEL_MAX)


def smooth_level(raw: np.ndarray, fps: float, settings: ReactSettings | None = None
                 ) -> np.ndarray:
    """Smooth a level trace with the filter ``settings.smoothing`` names.

    Parameters
    ----------
    raw : ndarray, shape (n_frames,)
    fps : float
    settings : ReactSettings, optional
        ``smoothing`` (one of :data:`SMOOTHERS`), ``kalman_q``, ``kalman_r``, ``kalman_gate``,
        ``kalman_max_rejects``, ``exp_tau``. Default: ``ReactSettings()``.

    Returns
    -------
    ndarray, shape (n_frames,)
    """
    s = ReactSettings() if settings is None else settings
    if s.smoothing == "kalman":
        return kalman_level(raw, fps, q=float(s.kalman_q), r=float(s.kalman_r),
                            gate=float(s.kalman_gate), max_rejects=int(s.kalman_max_rejects))
    if s.smoothing == "exponential":
        return exponential_level(raw, fps, tau=float(s.exp_tau))
    z = _check(raw, fps)  # "none" (the settings admit no other value)
    return np.clip(z, LEVEL_MIN, LEVEL_MAX)
