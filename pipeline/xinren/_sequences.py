"""Test sequences of Sec. VII-A2: animator servo sequences and performer landmark sequences.

Animator sequences. Six categories (happy, anger, disgust, sad, surprise, fear) x five
neutral-peak-neutral sequences in servo space. Each category has a peak servo vector
(:data:`ANIMATOR_PEAKS`, what an animator would key); a sequence holds the rest ``C0``, rises to
``C0 + a (C_peak - C0)`` with a smooth-step profile, holds, returns and holds neutral again. The
peak amplitude ``a`` (0.7-1.0), per-channel offsets (+-10 counts), per-channel delays (+-2 frames)
and the rise/hold/fall durations are drawn from the generator; commands are whole servo counts.

Performer sequences. 68-point human landmark sequences with neutral-peak-neutral intensity from
the synthetic face generator (:func:`emoreact.pipeline.faces.expression_landmarks`), small
landmark jitter (tracker noise) and small head rotation, which :func:`retarget_68_to_48` removes.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["CATEGORIES", "ANIMATOR_PEAKS", "PERFORMER_EXPRESSIONS", "intensity_profile",
           "animator_sequences", "performer_sequences"]

CATEGORIES = ("happy", "anger", "disgust", "sad", "surprise", "fear")
# category -> the faces generator's expression name
PERFORMER_EXPRESSIONS = {"happy": "happy", "anger": "angry", "disgust": "disgusted", "sad": "sad",
                         "surprise": "surprised", "fear": "fearful"}
# CH1 brow, CH2 cheek, CH3 eyelid, CH4 eye L/R, CH5 eye U/D, CH6 mouth, CH7 corner
ANIMATOR_PEAKS = {
    "happy":    [150, 220, 140, 128, 135, 70, 235],
    "anger":    [30, 60, 215, 128, 128, 40, 20],
    "disgust":  [70, 170, 110, 128, 120, 55, 15],
    "sad":      [175, 30, 115, 128, 80, 25, 5],
    "surprise": [250, 30, 250, 128, 140, 210, 60],
    "fear":     [215, 70, 235, 90, 128, 120, 10],
}


def intensity_profile(n_rise: int, n_hold: int, n_fall: int, n_pad: int) -> np.ndarray:
    """Neutral-peak-neutral intensity in [0, 1]: pad, smooth-step rise, hold, fall, pad; (T,)."""
    def ramp(n: int) -> np.ndarray:
        s = np.linspace(0.0, 1.0, n + 2)[1:-1]
        return s * s * (3.0 - 2.0 * s)
    return np.concatenate([np.zeros(n_pad), ramp(n_rise), np.ones(n_hold), ramp(n_fall)[::-1],
                           np.zeros(n_pad)])


def _durations(rng: np.random.Generator, fps: float) -> tuple[int, int, int, int]:
    return (int(round(rng.uniform(0.5, 0.8) * fps)), int(round(rng.uniform(0.3, 0.6) * fps)),
            int(round(rng.uniform(0.5, 0.8) * fps)), int(round(0.4 * fps)))


def animator_sequences(rest: np.ndarray, rng: np.random.Generator, n_per_category: int = 5,
                       fps: float = 30.0) -> list[dict]:
    """The animators' servo sequences.

    Returns
    -------
    list of dict
        ``category`` (str), ``servos`` (T, 7) float whole counts in [0, 255], ``intensity`` (T,).
    """
    if n_per_category < 1:
        raise ConfigError("[xinren] animator_per_category must be >= 1")
    rest = np.asarray(rest, dtype=float)
    out = []
    for cat in CATEGORIES:
        peak = np.asarray(ANIMATOR_PEAKS[cat], dtype=float)
        for _ in range(n_per_category):
            prof = intensity_profile(*_durations(rng, fps))
            amp = rng.uniform(0.7, 1.0)
            target = np.clip(peak + rng.uniform(-10, 10, 7) * (peak != rest), 0, 255)
            delays = rng.integers(-2, 3, 7)
            servo = np.empty((len(prof), 7))
            for j in range(7):
                pj = np.interp(np.arange(len(prof)) - delays[j], np.arange(len(prof)), prof)
                servo[:, j] = rest[j] + amp * pj * (target[j] - rest[j])
            out.append({"category": cat, "servos": np.clip(np.round(servo), 0, 255),
                        "intensity": prof * amp})
    return out


def performer_sequences(rng: np.random.Generator, n_series: int = 20, fps: float = 30.0,
                        jitter: float = 0.01, head_roll_deg: float = 1.0,
                        subject_seed: int = 0) -> list[dict]:
    """Human performer landmark sequences (68-point iBUG markup), neutral-peak-neutral.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_series : int
        How many series (the seed uses 20); categories cycle through :data:`CATEGORIES`.
    fps : float
        Camera rate (30 frames/s in Sec. VII-A2).
    jitter : float
        Landmark noise in inter-ocular-distance units (tracker noise).
    head_roll_deg : float
        Standard deviation of a slow head roll added per series.
    subject_seed : int
        The performer's identity in the faces generator.

    Returns
    -------
    list of dict
        ``category``, ``landmarks68`` (T, 68, 2) float, ``neutral68`` (68, 2), ``intensity`` (T,).
    """
    from ..faces import expression_landmarks  # the faces stage's landmark generator

    if n_series < 1:
        raise ConfigError("[xinren] performer_series must be >= 1")
    out = []
    for k in range(n_series):
        cat = CATEGORIES[k % len(CATEGORIES)]
        prof = intensity_profile(*_durations(rng, fps)) * rng.uniform(0.75, 1.0)
        t = len(prof)
        roll = np.cumsum(rng.normal(0, 1, t)) / np.sqrt(t) * head_roll_deg
        pose = np.c_[np.zeros(t), np.zeros(t), roll]
        lm = expression_landmarks(PERFORMER_EXPRESSIONS[cat], prof, rng, subject_seed=subject_seed,
                                  jitter=jitter, pose=pose)
        neutral = expression_landmarks(PERFORMER_EXPRESSIONS[cat], np.zeros(1), rng,
                                       subject_seed=subject_seed)[0]
        out.append({"category": cat, "landmarks68": lm.astype(float),
                    "neutral68": neutral.astype(float), "intensity": prof})
    return out
