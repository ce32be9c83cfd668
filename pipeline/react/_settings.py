"""``[react]`` settings: the reaction to a video (smoothing, gating, tracking, scheduling)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..errors import ConfigError
from ..settings import Settings

__all__ = ["SMOOTHERS", "ReactSettings"]

#: level filters of :func:`smooth_level`
SMOOTHERS = ("kalman", "exponential", "none")


@dataclass(frozen=True)
class ReactSettings(Settings):
    """Settings of ``emoreact react`` (the ``[react]`` section; comments there say more).

    Parameters
    ----------
    neutral_band : tuple of float
        ``(low, high)``, 1 <= low <= high <= 5: no gesture while the smoothed level is inside;
        ``()`` = the trajectory library's band.
    smoothing : {"kalman", "exponential", "none"}
        Level filter (:func:`smooth_level`).
    kalman_q, kalman_r, kalman_gate : float
        Kalman process noise (level²/s³), measurement sd (levels), outlier gate (innovation sd).
    kalman_max_rejects : int
        Consecutive outliers after which the level is taken to have really changed.
    exp_tau : float
        Exponential filter time constant, s.
    folder_fps : float
        Frame rate given to a folder of images.
    max_frames : int
        Read at most this many frames (0 = all).
    annotate : bool
        Write ``annotated.mp4``.
    baseline_frames : int
        Face frames the person's neutral is the median of (0 = all; a ``median`` model only).
    neutral_min_frames : int
        XIN-REN's neutral face needs at least this many frames in the neutral band.
    redetect_every, redetect_factor, window, size_ratio, max_shift, max_jump, min_face,
    lost_residual, crop
        Tracking (:class:`GuardedTracker`).
    max_novelty : float
        Out-of-range gate on the network's standardised inputs, training sd (0 = off).
    onset_s : float
        A gesture starts after this long a run of trusted frames calling for it, s.
    """

    SECTION: ClassVar[str] = "react"

    neutral_band: tuple[float, ...] = (2.5, 3.5)
    smoothing: str = "kalman"
    kalman_q: float = 2.0
    kalman_r: float = 0.25
    kalman_gate: float = 3.0
    kalman_max_rejects: int = 4
    exp_tau: float = 0.3
    folder_fps: float = 25.0
    max_frames: int = 0
    annotate: bool = True
    baseline_frames: int = 0
    neutral_min_frames: int = 5
    redetect_every: int = 25
    redetect_factor: float = 1.5
    window: int = 50
    size_ratio: float = 1.25
    max_shift: float = 0.15
    max_jump: float = 0.1
    min_face: float = 0.7
    lost_residual: float = 0.9
    crop: float = 1.0
    max_novelty: float = 4.0
    onset_s: float = 0.2

    def validate(self) -> None:
        nb = self.neutral_band
        if not isinstance(nb, tuple) or (nb and not (
                len(nb) == 2 and all(isinstance(b, (int, float)) and not isinstance(b, bool)
                                     for b in nb) and 1.0 <= nb[0] <= nb[1] <= 5.0)):
            raise ConfigError(f"[react] neutral_band / --neutral-band must be [low, high] with "
                              f"1 <= low <= high <= 5 (or [] for the library's), got {nb!r}")
        self.check_choice("smoothing", SMOOTHERS)
        for key in ("kalman_q", "kalman_r", "kalman_gate", "exp_tau", "folder_fps",
                    "redetect_factor", "size_ratio", "max_shift", "max_jump", "lost_residual"):
            self.check_number(key, 0.0, lo_open=True)
        self.check_number("kalman_max_rejects", 0, integer=True)
        self.check_number("max_frames", 0, integer=True,
                          what="--max-frames ([react] max_frames)")
        self.check_number("baseline_frames", 0, integer=True,
                          what="[react] baseline_frames / --baseline-frames")
        self.check_number("neutral_min_frames", 1, integer=True)
        self.check_number("redetect_every", 0, integer=True)
        self.check_number("window", 1, integer=True)
        self.check_number("min_face", 0.0, 1.0, lo_open=True)
        self.check_number("crop", 0.0)
        self.check_number("max_novelty", 0.0, what="[react] max_novelty / --max-novelty (0 = off)")
        self.check_number("onset_s", 0.0, what="[react] onset_s (seconds)")
        self.check_flag("annotate")

    @property
    def frame_limit(self) -> int | None:
        """``max_frames`` as a limit for :func:`iter_frames` (None = the whole video)."""
        return int(self.max_frames) or None
