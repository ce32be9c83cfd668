"""Level schedules of the synthetic video: keyframes ``time s : level`` and their interpolation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..errors import ConfigError

__all__ = ["parse_schedule", "level_schedule"]


def parse_schedule(text: str | Sequence | np.ndarray) -> np.ndarray:
    """Parse ``"t0:level0, t1:level1, ..."`` (seconds, levels 1..5) into keyframes.

    Parameters
    ----------
    text : str or sequence of (time, level) pairs
        ``[prepare] video_schedule``; a list of pairs is accepted too.

    Returns
    -------
    ndarray, shape (m, 2), float
        Times (s, starting at 0 and strictly increasing) and levels in [1, 5]; ``m >= 2``.

    Raises
    ------
    ConfigError
        Malformed text, fewer than two keyframes, times not starting at 0 or not increasing,
        levels outside [1, 5].
    """
    if isinstance(text, (list, tuple, np.ndarray)):
        pairs = np.asarray(text, dtype=float)
    else:
        try:
            pairs = np.array([[float(v) for v in item.split(":")] for item in str(text).split(",")
                              if item.strip()])
        except ValueError:
            raise ConfigError(f"schedule {text!r}: expected 'time:level, time:level, ...'") \
                from None
    if pairs.ndim != 2 or pairs.shape[1] != 2 or len(pairs) < 2:
        raise ConfigError(f"schedule {text!r}: need at least two 'time:level' keyframes")
    t, lv = pairs[:, 0], pairs[:, 1]
    if not np.isfinite(pairs).all() or t[0] != 0 or (np.diff(t) <= 0).any():
        raise ConfigError(f"schedule {text!r}: times must start at 0 and increase")
    if lv.min() < 1 or lv.max() > 5:
        raise ConfigError(f"schedule {text!r}: levels must lie in [1, 5]")
    return pairs


def level_schedule(schedule: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame times and levels through the keyframes.

    Shape-preserving (PCHIP) interpolation, so levels never overshoot a keyframe (holds stay
    flat, ramps are smooth): ``level(t_i) = pchip(schedule)(i / fps)`` for frames
    ``i = 0 .. floor(T * fps)``, ``T`` the last keyframe's time.

    Parameters
    ----------
    schedule : ndarray, shape (m, 2)
        From :func:`parse_schedule`.
    fps : float

    Returns
    -------
    times : ndarray, shape (n,), s
    levels : ndarray, shape (n,), in [1, 5]
    """
    n = int(np.floor(schedule[-1, 0] * fps + 1e-9)) + 1
    t = np.arange(n) / fps
    lv = PchipInterpolator(schedule[:, 0], schedule[:, 1])(t)
    return t, np.clip(lv, 1.0, 5.0)
