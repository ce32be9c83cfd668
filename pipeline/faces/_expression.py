"""Expression geometry: the 1..5 emotion level and the discrete classes as landmark displacements.

An expression is a small set of *controls* (IOD units, "up" meaning towards the brows), loosely the
FACS action units the seeds' AAM features respond to: inner/outer brow raise (AU1/AU2), brow
lowering and drawing together (AU4), upper-lid raise/droop (AU5/AU43), lower-lid raise and cheek
raise (AU6/AU7), nose wrinkle (AU9), upper-lip raise (AU10), lip-corner pull up/out (AU12/AU20),
lip-corner depress (AU15), chin raise (AU17), lip press (AU24) and jaw drop (AU26).
:func:`apply_controls` turns them into displacements of a 68-point shape in the face frame.

The level maps to controls through ``s = (level - 3) / 2`` in [-1, 1]: the happy part ``max(s, 0)``
and the sad part ``max(-s, 0)`` each drive their controls linearly, with opposite signs where a
feature moves both ways, so every control is monotonic in the level (see :func:`level_controls`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ._shape import BROW_L, BROW_R

__all__ = ["CONTROL_NAMES", "Expressiveness", "OTHER_EXPRESSIONS", "apply_controls",
           "expression_controls", "level_controls", "sanitize"]

CONTROL_NAMES = (
    "brow_inner_up", "brow_outer_up", "brow_in",
    "upper_lid_up", "upper_lid_obliq", "lower_lid_up", "cheek_up",
    "nose_up", "nostril_out",
    "corner_up", "corner_out", "upper_lip_up", "lower_lip_up", "lip_press", "jaw_drop",
)

#: Discrete classes rendered besides the sad..happy continuum.
OTHER_EXPRESSIONS = ("angry", "surprised", "fearful", "disgusted")


@dataclass(frozen=True)
class Expressiveness:
    """How strongly one person shows expressions (per-subject variation).

    Attributes
    ----------
    happy, sad : float
        Gain on the happy and sad halves of the level (about 0.55..1.5).
    mouth, brows, eyes, cheeks : float
        Per-feature gains (about 0.8..1.2).
    asymmetry : float
        Image-left side moves by ``1 + asymmetry``, image-right by ``1 - asymmetry``.
    """

    happy: float = 1.0
    sad: float = 1.0
    mouth: float = 1.0
    brows: float = 1.0
    eyes: float = 1.0
    cheeks: float = 1.0
    asymmetry: float = 0.0

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "Expressiveness":
        g = rng.uniform(0.65, 1.35)
        u = rng.uniform(0.85, 1.15, size=2)
        f = rng.uniform(0.8, 1.2, size=4)
        return cls(happy=g * u[0], sad=g * u[1], mouth=f[0], brows=f[1], eyes=f[2],
                   cheeks=f[3], asymmetry=rng.uniform(-0.12, 0.12))


def level_controls(level: np.ndarray, ex: Expressiveness = Expressiveness()) -> dict[str, np.ndarray]:
    """Controls for emotion levels 1 (very sad) .. 3 (neutral) .. 5 (very happy).

    Every control is a monotonic (piecewise linear) function of the level: lip corners rise and
    the mouth widens; the inner brows fall and the brows' obliquity (inner raised, outer lowered)
    shrinks; the lower lids and cheeks rise; the mouth opens above level 3.5 (a closed smile first,
    then an open one); the chin raise and upper-lid droop of sadness fade out towards 3.

    Parameters
    ----------
    level : ndarray, shape (T,)
        In [1, 5].
    ex : Expressiveness

    Returns
    -------
    dict of str to ndarray, shape (T,)
    """
    level = np.asarray(level, dtype=float)
    s = np.clip((level - 3.0) / 2.0, -1.0, 1.0)
    h = np.maximum(s, 0.0) * ex.happy
    d = np.maximum(-s, 0.0) * ex.sad
    opening = np.maximum(np.maximum(s, 0.0) - 0.25, 0.0) / 0.75 * ex.happy
    z = np.zeros_like(s)
    return {
        "brow_inner_up": ex.brows * (0.16 * d - 0.015 * h),
        "brow_outer_up": ex.brows * (-0.05 * d + 0.02 * h),
        "brow_in": ex.brows * (0.035 * d),
        "upper_lid_up": ex.eyes * (-0.04 * d),
        "upper_lid_obliq": ex.eyes * (0.035 * d),
        "lower_lid_up": ex.eyes * (0.065 * h - 0.015 * d),
        "cheek_up": ex.cheeks * (0.08 * h - 0.02 * d),
        "nose_up": 0.015 * h,
        "nostril_out": 0.025 * h,
        "corner_up": ex.mouth * (0.18 * h - 0.12 * d),
        "corner_out": ex.mouth * (0.11 * h - 0.035 * d),
        "upper_lip_up": ex.mouth * (0.03 * h),
        "lower_lip_up": ex.mouth * (0.045 * d),
        "lip_press": ex.mouth * (0.02 * d),
        "jaw_drop": ex.mouth * 0.17 * opening + z,
    }


_OTHER = {
    # name: control -> value at intensity 1
    "surprised": {"brow_inner_up": 0.21, "brow_outer_up": 0.18, "upper_lid_up": 0.07,
                  "lower_lid_up": -0.02, "corner_out": -0.08, "jaw_drop": 0.36,
                  "upper_lip_up": 0.02},
    "fearful": {"brow_inner_up": 0.17, "brow_outer_up": 0.05, "brow_in": 0.045,
                "upper_lid_up": 0.06, "lower_lid_up": 0.025, "corner_out": 0.12,
                "corner_up": -0.04, "jaw_drop": 0.12, "lower_lip_up": -0.02},
    "angry": {"brow_inner_up": -0.15, "brow_outer_up": -0.03, "brow_in": 0.07,
              "upper_lid_up": 0.02, "lower_lid_up": 0.035, "nostril_out": 0.03,
              "corner_out": -0.05, "corner_up": -0.03, "lip_press": 0.05, "lower_lip_up": 0.02},
    "disgusted": {"brow_inner_up": -0.09, "brow_outer_up": -0.02, "brow_in": 0.03,
                  "lower_lid_up": 0.045, "cheek_up": 0.035, "nose_up": 0.055, "nostril_out": 0.03,
                  "upper_lip_up": 0.10, "corner_up": -0.05, "corner_out": -0.02},
}


def expression_controls(expression: str, intensity: np.ndarray,
                        ex: Expressiveness = Expressiveness()) -> dict[str, np.ndarray]:
    """Controls for one expression at intensities in [0, 1].

    ``"happy"`` and ``"sad"`` are the level continuum (intensity 1 = level 5 or 1), ``"neutral"``
    is level 3; the others (:data:`OTHER_EXPRESSIONS`) are fixed control patterns scaled by
    intensity and the person's overall expressiveness.
    """
    t = np.clip(np.asarray(intensity, dtype=float), 0.0, 1.0)
    if expression == "happy":
        return level_controls(3.0 + 2.0 * t, ex)
    if expression == "sad":
        return level_controls(3.0 - 2.0 * t, ex)
    if expression == "neutral":
        return level_controls(np.full_like(t, 3.0), ex)
    if expression not in _OTHER:
        raise ConfigError(f"unknown expression {expression!r}; expected one of "
                          f"{('happy', 'sad', 'neutral') + OTHER_EXPRESSIONS}")
    gain = 0.5 * (ex.happy + ex.sad)
    feature = {"brow": ex.brows, "lid": ex.eyes, "cheek": ex.cheeks}
    out = {}
    for name in CONTROL_NAMES:
        g = next((v for k, v in feature.items() if k in name), ex.mouth)
        out[name] = _OTHER[expression].get(name, 0.0) * gain * g * t
    return out


def _side_weights(x: np.ndarray, centre: float, half: float) -> np.ndarray:
    return np.clip((x - centre) / max(half, 1e-9), -1.0, 1.0)


def apply_controls(shape: np.ndarray, c: dict[str, float], asymmetry: float = 0.0) -> np.ndarray:
    """Displace a face-frame shape (68, 2) by expression controls (scalars, IOD units).

    The lip-corner lift is spread over the lips with weight ``rel**2`` (``rel`` the horizontal
    position between the corners, -1..1), so the lip centre stays put and the lips bend: corners up
    gives the upward (smile) curvature, corners down the downturned one.
    """
    s = np.array(shape, dtype=float)
    d = np.zeros_like(s)
    x = s[:, 0]
    # brows: weight 0 at the outer end, 1 at the inner end
    w_in = np.linspace(0.0, 1.0, 5)
    for idx, w in ((BROW_R, w_in), (BROW_L, w_in[::-1])):
        d[idx, 1] -= c["brow_outer_up"] * (1 - w) + c["brow_inner_up"] * w
        d[idx, 0] -= np.sign(x[idx]) * c["brow_in"] * w
    # upper lids: 37, 38 (right; 38 inner) and 43, 44 (left; 43 inner)
    for outer, inner in ((37, 38), (44, 43)):
        d[outer, 1] -= c["upper_lid_up"] - 0.5 * c["upper_lid_obliq"]
        d[inner, 1] -= c["upper_lid_up"] + 0.5 * c["upper_lid_obliq"]
    d[[40, 41, 46, 47], 1] -= c["lower_lid_up"]
    # cheeks: the jaw contour between ear and mouth level rises and bulges out
    cw = np.array([0.4, 0.9, 1.0, 0.6])
    for idx in (np.arange(1, 5), np.arange(15, 11, -1)):
        d[idx, 1] -= c["cheek_up"] * cw
        d[idx, 0] += np.sign(x[idx]) * 0.3 * c["cheek_up"] * cw
    # nose
    d[31:36, 1] -= c["nose_up"]
    d[[29, 30], 1] -= 0.4 * c["nose_up"]
    d[[31, 35], 0] += np.sign(x[[31, 35]]) * c["nostril_out"]
    d[[32, 34], 0] += np.sign(x[[32, 34]]) * 0.5 * c["nostril_out"]
    # mouth
    mc = 0.5 * (s[48] + s[54])
    hw = 0.5 * abs(s[54, 0] - s[48, 0])
    mouth = np.arange(48, 68)
    rel = _side_weights(x[mouth], mc[0], hw)
    wc = rel ** 2
    d[mouth, 1] -= c["corner_up"] * wc
    d[mouth, 0] += c["corner_out"] * rel * np.abs(rel)
    upper_outer = np.arange(49, 54)
    upper_inner = np.arange(61, 64)
    lower_outer = np.arange(55, 60)
    lower_inner = np.arange(65, 68)
    mid = lambda idx: 1.0 - _side_weights(x[idx], mc[0], hw) ** 2  # noqa: E731
    d[upper_outer, 1] -= c["upper_lip_up"] * mid(upper_outer)
    d[upper_inner, 1] -= c["upper_lip_up"] * mid(upper_inner)
    d[upper_outer, 1] += c["lip_press"] * mid(upper_outer)
    d[lower_outer, 1] -= c["lip_press"] * mid(lower_outer)
    for idx in (lower_outer, lower_inner):
        d[idx, 1] += (c["jaw_drop"] - c["lower_lip_up"]) * mid(idx)
    chin = np.arange(4, 13)
    cw = np.array([0.1, 0.35, 0.65, 0.9, 1.0, 0.9, 0.65, 0.35, 0.1])
    d[chin, 1] += (c["jaw_drop"] * 0.9 - 0.4 * c["lower_lip_up"]) * cw
    if asymmetry:
        d *= (1.0 - asymmetry * np.sign(x))[:, None]
    return sanitize(s + d)


def sanitize(s: np.ndarray) -> np.ndarray:
    """Keep a shape physically possible: lips and eyelids never cross (in place, returned)."""
    # inner lips: lower at or below upper (pairs facing each other)
    for up, lo in ((61, 67), (62, 66), (63, 65)):
        if s[lo, 1] < s[up, 1]:
            s[up, 1] = s[lo, 1] = 0.5 * (s[up, 1] + s[lo, 1])
    for up, lo in ((50, 61), (51, 62), (52, 63)):
        s[up, 1] = min(s[up, 1], s[lo, 1] - 0.03)
    for lo, li in ((56, 65), (57, 66), (58, 67)):
        s[lo, 1] = max(s[lo, 1], s[li, 1] + 0.04)
    # eyelids: at least a slit open
    for up, lo in ((37, 41), (38, 40), (43, 47), (44, 46)):
        if s[lo, 1] - s[up, 1] < 0.03:
            m = 0.5 * (s[lo, 1] + s[up, 1])
            s[up, 1], s[lo, 1] = m - 0.015, m + 0.015
    return s
