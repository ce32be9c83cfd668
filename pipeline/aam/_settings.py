"""``[fit_aam]`` settings: building the Active Appearance Model and fitting it to every face."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from ..errors import ConfigError
from ..settings import Settings
from ._algorithms import ALGORITHMS
from ._appearance import FEATURES
from ._detect import HaarDetector
from ._model import retry_shift_values

__all__ = ["FitAAMSettings"]


@dataclass(frozen=True)
class FitAAMSettings(Settings):
    """Settings of ``emoreact fit-aam`` (the ``[fit_aam]`` section; its comments say more).

    Parameters
    ----------
    scales : tuple of float
        Resolution levels, coarse to fine, as fractions in (0, 1] of the finest frame.
    diagonal : float
        Mean-shape bounding-box diagonal in the finest frame, px (>= 20).
    colour : bool
        BGR textures (needs a colour data set).
    features : {"grey", "igo", "hog"}
        Dense feature image the texture is sampled from (:data:`FEATURES`).
    image_diagonal : float
        Shape diagonal (px) of the image the finest level samples; 0 = ``diagonal``, else >= 20.
    shape_variance, texture_variance, appearance_variance : float in (0, 1]
        Variance kept by the shape (Equ. 1), texture (Equ. 3) and combined (Equ. 4-5) PCA.
    max_shape_modes, max_texture_modes : int >= 1
    shape_clip : float > 0
        ``|b_s|`` limit while fitting, standard deviations.
    tolerance : float >= 0
        Convergence test: a level stops when no landmark moves more than this, frame px.
    mirror_fit : bool
        The model's fits also fit the left-right mirrored image and average the two
        (:func:`~._fit.fit_aam` ``mirror``; 68-point markup only): twice the cost, lower error.
    retry_shifts : tuple of float in (0, 0.5]
        The model's fits flagged not converged are fitted again from the start shifted by each
        of these (fractions of its width) along ±x and ±y, keeping the lowest residual
        (:func:`~._fit.fit_aam` ``retry``); empty = one fit.
    poic_iterations, aic_iterations : int >= 1
        Iteration limits of project-out and alternating inverse compositional fitting.
    sdm_stages, sdm_pixels, sdm_perturbations, sdm_max_samples : int >= 1
        Regression cascade: stages per scale, texture pixels read, perturbed starts per training
        face, cap on training samples.
    sdm_outer_width : float >= 0
        Width of the band outside the mesh the cascade also reads, as a fraction of the mean
        shape's diagonal (0 = the mesh only): the outline's other side (:func:`~._warp.outer_band`).
    sdm_outer_pixels : int >= 0
        Points of that band read (a fixed random subset).
    sdm_ridge : float >= 0
        Ridge penalty relative to the mean feature energy.
    sdm_broad_fraction : float in [0, 1]
        Share of training starts drawn from the broad Gaussian ``sdm_spread``.
    sdm_spread : tuple of 3 float >= 0
        Its sd of log-scale, rotation (degrees), shift (face-box diagonals).
    candidates : tuple of str
        Algorithms measured per scale at build time (non-empty; names of ``ALGORITHMS``).
    time_budget_ms : float > 0
        The chosen plan's estimated median fit time must be within this (if any plan is).
    select_faces : int >= 1
        Validation faces of that measurement.
    residual_quantile : float in (0, 1]
    residual_margin : float > 0
        Quality threshold = this quantile of the residuals at the true shapes × the margin.
    box_max_faces : int >= 0
        Training faces run through the Haar detector for the box template.
    scale_factor : float > 1
    min_neighbors : int >= 0
    min_size_frac : float in [0, 1]
        Haar cascade parameters (:class:`HaarDetector`).
    min_size_max_px : float >= 0
        Cap on the smallest face side, px (0 = none): ``min_size_frac`` of a large frame's
        shorter side would miss every face smaller than it (20 % of a 1080p frame is 216 px);
        capped, a face of this size is found at any resolution.
    fallback_cascade : str
        Another of OpenCV's frontal-face cascades (:data:`~._detect.FALLBACK_CASCADES`) tried
        where the default finds no face ("" = none); the box template is the default's.
    algorithm : str
        Fit plan: ``"auto"`` (the one measured at build time) or one algorithm name for every
        scale, or one per scale, comma-separated.
    overlay_faces : int >= 0
        Test faces drawn in ``aam_fits.png``.

    Limits (:attr:`LIMITS`, checked before any work; README "Limits"): diagonal <= 2,048,
    image_diagonal <= 8,192, max_shape_modes <= 1,000, max_texture_modes <= 10,000,
    poic_iterations <= 10,000, aic_iterations <= 10,000, sdm_stages <= 100,
    sdm_pixels <= 1,000,000, sdm_outer_pixels <= 1,000,000, sdm_perturbations <= 1,000,
    sdm_max_samples <= 10,000,000, select_faces <= 1,000,000, box_max_faces <= 1,000,000, min_neighbors <= 100,
    overlay_faces <= 1,000.
    """

    SECTION: ClassVar[str] = "fit_aam"
    LIMITS: ClassVar[dict[str, float]] = {
        "diagonal": 2_048, "image_diagonal": 8_192, "max_shape_modes": 1_000,
        "max_texture_modes": 10_000, "poic_iterations": 10_000, "aic_iterations": 10_000,
        "sdm_stages": 100, "sdm_pixels": 1_000_000, "sdm_outer_pixels": 1_000_000,
        "sdm_perturbations": 1_000,
        "sdm_max_samples": 10_000_000, "select_faces": 1_000_000, "box_max_faces": 1_000_000,
        "min_neighbors": 100, "overlay_faces": 1_000,
    }
    #: the keys that only steer fitting: every other key makes the model, and is the config that
    #: ``aam.h5`` stores (:meth:`build_config`)
    FIT_ONLY: ClassVar[tuple[str, ...]] = ("algorithm", "overlay_faces")

    scales: tuple[float, ...] = (0.5, 1.0)
    diagonal: float = 90.0
    colour: bool = False
    features: str = "grey"
    image_diagonal: float = 0.0
    shape_variance: float = 0.95
    max_shape_modes: int = 30
    texture_variance: float = 0.95
    max_texture_modes: int = 120
    appearance_variance: float = 0.98
    shape_clip: float = 3.0
    tolerance: float = 0.05
    mirror_fit: bool = False
    retry_shifts: tuple[float, ...] = ()
    poic_iterations: int = 20
    aic_iterations: int = 8
    sdm_stages: int = 3
    sdm_pixels: int = 1200
    sdm_perturbations: int = 12
    sdm_outer_width: float = 0.0
    sdm_outer_pixels: int = 400
    sdm_ridge: float = 0.05
    sdm_max_samples: int = 20000
    sdm_broad_fraction: float = 0.5
    sdm_spread: tuple[float, ...] = (0.06, 5.0, 0.05)
    candidates: tuple[str, ...] = ("poic", "aic", "sdm")
    time_budget_ms: float = 4.0
    select_faces: int = 100
    residual_quantile: float = 0.99
    residual_margin: float = 1.25
    box_max_faces: int = 2000
    scale_factor: float = 1.05
    min_neighbors: int = 4
    min_size_frac: float = 0.2
    min_size_max_px: float = 40.0
    fallback_cascade: str = ""
    algorithm: str = "auto"
    overlay_faces: int = 18

    def validate(self) -> None:
        scales = self.scales
        if (not isinstance(scales, tuple) or not scales
                or any(isinstance(f, bool) or not isinstance(f, (int, float)) for f in scales)
                or any(not (0 < f <= 1.0) for f in scales) or sorted(scales) != list(scales)):
            raise ConfigError(f"[fit_aam] scales must be increasing fractions in (0, 1], got "
                              f"{list(scales) if isinstance(scales, tuple) else scales!r}")
        self.check_number("diagonal", 20)
        self.check_flag("colour", "mirror_fit")
        if self.features not in FEATURES:
            raise ConfigError(f"[fit_aam] features: unknown {self.features!r} "
                              f"(known: {', '.join(FEATURES)})")
        self.check_number("image_diagonal", 0)
        if not (self.image_diagonal == 0 or self.image_diagonal >= 20):
            raise ConfigError(f"[fit_aam] image_diagonal must be 0 (= diagonal) or >= 20 px, "
                              f"got {self.image_diagonal}")
        for key in ("shape_variance", "texture_variance", "appearance_variance",
                    "residual_quantile"):
            self.check_number(key, 0.0, 1.0, lo_open=True)
        for key in ("max_shape_modes", "max_texture_modes", "poic_iterations", "aic_iterations",
                    "sdm_stages", "sdm_pixels", "sdm_perturbations", "sdm_max_samples",
                    "select_faces"):
            self.check_number(key, 1, integer=True)
        for key in ("box_max_faces", "min_neighbors", "overlay_faces", "sdm_outer_pixels"):
            self.check_number(key, 0, integer=True)
        for key in ("shape_clip", "time_budget_ms", "residual_margin"):
            self.check_number(key, 0.0, lo_open=True)
        self.check_number("tolerance", 0.0)
        self.check_number("sdm_ridge", 0.0)
        self.check_number("sdm_outer_width", 0.0, 0.3)
        self.check_number("sdm_broad_fraction", 0.0, 1.0)
        spread = self.sdm_spread
        if not isinstance(spread, tuple) or len(spread) != 3:
            raise ConfigError(f"[fit_aam] sdm_spread must be [log-scale sd, rotation sd (deg), "
                              f"shift sd], got {spread!r}")
        for j, v in enumerate(spread):
            self.check_number("sdm_spread", 0.0, value=v, what=f"[fit_aam] sdm_spread[{j}]")
        try:
            retry_shift_values(self.retry_shifts)
        except ValueError as exc:
            raise ConfigError(f"[fit_aam] {exc}") from None
        cands = self.candidates
        bad = [a for a in cands if a not in ALGORITHMS] if isinstance(cands, tuple) else cands
        if bad or not cands:
            raise ConfigError(f"[fit_aam] candidates: unknown algorithm(s) {bad!r} "
                              f"(known: {', '.join(ALGORITHMS)})")
        self.check_number("scale_factor", 1.0, lo_open=True)
        self.check_number("min_size_frac", 0.0, 1.0)
        self.check_number("min_size_max_px", 0.0)
        self.detector                        # HaarDetector refuses an unknown fallback cascade
        self.plan_names()                     # a typo never rebuilds or replaces an artefact

    # -- derived views ----------------------------------------------------------------------------
    def build_config(self) -> dict[str, Any]:
        """The ``[fit_aam]`` keys that make the model (all but :attr:`FIT_ONLY`), as TOML-ready
        values: the config ``aam.h5`` stores and :func:`~..artefacts.is_current` compares."""
        return {k: v for k, v in self.as_config().items() if k not in self.FIT_ONLY}

    def plan_names(self) -> tuple[str, ...] | None:
        """The algorithm names of :attr:`algorithm` (None for ``"auto"``: the measured plan).

        Raises
        ------
        ConfigError
            A name that is not an algorithm.
        """
        if not isinstance(self.algorithm, str):
            raise ConfigError(f"[fit_aam] algorithm must be a string, got {self.algorithm!r}")
        if self.algorithm in ("", "auto"):
            return None
        names = tuple(a.strip() for a in self.algorithm.split(","))
        bad = [a for a in names if a not in ALGORITHMS]
        if bad:
            raise ConfigError(f"--algorithm ([fit_aam] algorithm): unknown {bad} "
                              f"(known: auto, {', '.join(ALGORITHMS)})")
        return names

    @property
    def detector(self) -> HaarDetector:
        """The Haar detector these settings describe (stored in the model's ``meta``)."""
        return HaarDetector(scale_factor=self.scale_factor, min_neighbors=self.min_neighbors,
                            min_size_frac=self.min_size_frac,
                            min_size_max_px=self.min_size_max_px,
                            fallback=self.fallback_cascade)
