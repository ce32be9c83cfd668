"""``[react]`` settings: the reaction to a video (smoothing, gating, tracking, scheduling)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..errors import ConfigError
from ..emotion._data import NEUTRAL_ESTIMATORS
from ..settings import Settings

__all__ = ["FACE_MODES", "PERSON_RULES", "SMOOTHERS", "ReactSettings"]

#: level filters of :func:`smooth_level`
SMOOTHERS = ("kalman", "exponential", "none")
#: ``faces``: the single largest face (one track), or every face with a stable id
FACE_MODES = ("largest", "all")
#: ``person`` rules besides a face id (:func:`choose_person`)
PERSON_RULES = ("largest", "centre")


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
        Frame rate given to a folder of images, 0.1 .. 1000.
    max_frames : int
        Read at most this many frames (0 = all).
    annotate : bool
        Write ``annotated.mp4``.
    baseline_frames : int
        Face frames the person's neutral is estimated from (0 = all; a ``median`` model only).
    baseline_estimator : {"mode", "median"}
        How (:func:`emoreact.pipeline.emotion.person_baseline`): the densest point of the
        person's features near their median, or the median.
    baseline_bandwidth : float
        The mode's kernel sd, robust sd of the person's features (> 0, <= 100).
    neutral_min_frames : int
        XIN-REN's neutral face needs at least this many frames in the neutral band.
    redetect_every, redetect_factor, window, size_ratio, max_shift, max_jump, min_face,
    lost_residual, crop, search, track_levels, track_predict, track_refit, track_mirror
        Tracking (:class:`GuardedTracker`).
    absent_after, absent_scan_every : int
        After ``absent_after`` frames in a row without a face, the whole-frame search for one
        runs on every ``absent_scan_every``-th frame only, until a face is found (1 = every
        frame; :class:`~emoreact.pipeline.react.AbsentScan`).
    max_novelty : float
        Out-of-range gate on the network's standardised inputs, training sd (0 = off).
    max_residual_ratio : float
        Occlusion gate: a face frame whose fit residual is above this many times the face's
        median residual is untrusted (0 = off, <= 100; :func:`~emoreact.pipeline.react.fit_outliers`).
    max_residual_z : float
        ... and so is one more than this many robust sd of the residual above that median (0 =
        off, <= 1000).
    onset_s : float
        A gesture starts after this long a run of trusted frames calling for it, s (0.5: the
        robot answers macro-expressions, 0.5-4 s, and not briefer facial movements such as
        micro-expressions or a talker's brow flashes).
    onset_evidence : float
        ... and once the level's excess beyond the neutral band, integrated over that run,
        reaches this many level-seconds (0 = off; 0.25: the 0.5 s at half a level beyond the
        band; :func:`~emoreact.pipeline.react.schedule_reactions`).
    faces : {"largest", "all"}
        ``"largest"``: one track of the largest face (:class:`GuardedTracker`); ``"all"``: every
        face, each its own track with a stable id and its own level trace (:class:`FaceTracks`).
    person : str
        With ``faces = "all"``, whom the robots react to (:func:`choose_person`): ``"largest"``,
        ``"centre"`` or a face id (``"0"``, ``"1"``...).
    max_faces : int
        With ``faces = "all"``: at most this many faces tracked at once (new ones wait).
    reid_s, reid_distance, reid_similarity
        Re-identification (``faces = "all"``): a face lost less than ``reid_s`` s ago keeps its
        id when a new face is found within ``reid_distance`` box widths of where it was last
        seen and their appearance patches correlate at least ``reid_similarity`` (-1..1).

    Limits (:attr:`LIMITS`, checked before any work; README "Limits"): folder_fps <= 1,000,
    max_frames <= 100,000,000, baseline_frames <= 100,000,000, neutral_min_frames <= 1,000,000,
    redetect_every <= 1,000,000, window <= 100,000, kalman_max_rejects <= 1,000,000,
    absent_after <= 1,000,000, absent_scan_every <= 1,000.
    """

    SECTION: ClassVar[str] = "react"
    LIMITS: ClassVar[dict[str, float]] = {
        "folder_fps": 1_000, "max_frames": 100_000_000, "baseline_frames": 100_000_000,
        "neutral_min_frames": 1_000_000, "redetect_every": 1_000_000, "window": 100_000,
        "kalman_max_rejects": 1_000_000, "absent_after": 1_000_000, "absent_scan_every": 1_000,
    }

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
    baseline_estimator: str = "mode"
    baseline_bandwidth: float = 2.0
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
    search: float = 0.25
    track_levels: int = 1
    track_predict: bool = True
    track_refit: float = 1.25
    track_mirror: bool = False
    absent_after: int = 25
    absent_scan_every: int = 5
    max_novelty: float = 4.0
    max_residual_ratio: float = 2.0
    max_residual_z: float = 6.0
    onset_s: float = 0.5
    onset_evidence: float = 0.25
    faces: str = "largest"
    person: str = "largest"
    max_faces: int = 4
    reid_s: float = 2.0
    reid_distance: float = 1.0
    reid_similarity: float = 0.6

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
        self.check_choice("baseline_estimator", NEUTRAL_ESTIMATORS)
        self.check_number("baseline_bandwidth", 0.0, 100.0, lo_open=True)
        self.check_number("neutral_min_frames", 1, integer=True)
        self.check_number("redetect_every", 0, integer=True)
        self.check_number("window", 1, integer=True)
        self.check_number("min_face", 0.0, 1.0, lo_open=True)
        self.check_number("crop", 0.0)
        self.check_number("search", 0.0)
        self.check_number("track_levels", 0, integer=True)
        self.check_flag("track_predict")
        self.check_number("track_refit", 0.0, 100.0, what="[react] track_refit (0 = never)")
        self.check_flag("track_mirror")
        self.check_number("absent_after", 0, integer=True)
        self.check_number("absent_scan_every", 1, integer=True)
        self.check_number("max_novelty", 0.0, what="[react] max_novelty / --max-novelty (0 = off)")
        self.check_number("max_residual_ratio", 0.0, 100.0,
                          what="[react] max_residual_ratio (0 = off)")
        self.check_number("max_residual_z", 0.0, 1000.0, what="[react] max_residual_z (0 = off)")
        self.check_number("onset_s", 0.0, what="[react] onset_s (seconds)")
        self.check_number("onset_evidence", 0.0, 100.0,
                          what="[react] onset_evidence (level-seconds, 0 = off)")
        self.check_flag("annotate")
        # a folder of images played at 1e-300 fps would last longer than the universe
        self.check_number("folder_fps", 0.1, what="[react] folder_fps (>= 0.1)")
        self.check_choice("faces", FACE_MODES)
        self.person_id  # a person rule that is neither a rule nor an id is refused here
        self.check_number("max_faces", 1, integer=True, what="[react] max_faces")
        self.check_number("reid_s", 0.0, what="[react] reid_s (seconds)")
        self.check_number("reid_distance", 0.0, lo_open=True)
        self.check_number("reid_similarity", -1.0, 1.0)

    @property
    def person_id(self) -> int | None:
        """``person`` as a face id, or None for a rule (``"largest"``, ``"centre"``).

        Raises
        ------
        ConfigError
            Neither a rule nor a non-negative integer.
        """
        p = self.person
        if isinstance(p, str) and p in PERSON_RULES:
            return None
        text = str(p).strip() if isinstance(p, (str, int)) and not isinstance(p, bool) else ""
        if not text.isdigit():
            raise ConfigError(f"[react] person / --person must be one of {list(PERSON_RULES)} or "
                              f"a face id (0, 1, ...), got {p!r}")
        return int(text)

    @property
    def frame_limit(self) -> int | None:
        """``max_frames`` as a limit for :func:`iter_frames` (None = the whole video)."""
        return int(self.max_frames) or None
