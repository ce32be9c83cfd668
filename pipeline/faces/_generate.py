"""Synthetic data sets and landmark sequences: who, which expression, which scene.

The mix (``[prepare]``): per subject, ``round(other_fraction * n)`` images show one of the four
other classes (angry, surprised, fearful, disgusted, cycled from a random start, intensity
U(0.55, 1)), level NaN; the rest lie on the sad..happy continuum with levels stratified-uniform on
[1, 5] (so every subject covers the whole range), labelled sad (< 2.5), neutral ([2.5, 3.5]) or
happy (> 3.5). With the default 0.25 and 30 images: 22 continuum images and 8 others per subject;
the default 1200-face set has 27.7 % sad, 18.7 % neutral, 27.0 % happy and 6.7 % each of angry,
disgusted, fearful and surprised.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from ..dataset import EXPRESSIONS, FaceDataset, Provenance, subject_split
from ..errors import ConfigError
from ..threads import stage_threads
from ._expression import OTHER_EXPRESSIONS, apply_controls, expression_controls, level_controls
from ._render import Identity, Scene, draw_background, make_identity, project, render_face
from ._settings import PrepareSettings
from ._shape import load_shape_model, shape_modes_path

__all__ = ["level_label", "render_dataset", "synthetic_provenance", "sample_scene",
           "expression_landmarks", "level_landmarks", "face_box", "render_one"]

#: the frame of :func:`expression_landmarks` and :func:`level_landmarks`: the data set's default
#: inter-ocular distance / image size
_SEQUENCE_IOD_FRACTION = PrepareSettings.iod_fraction


def level_label(level: np.ndarray) -> np.ndarray:
    """7-class id (:data:`EXPRESSIONS`) of continuum levels: sad < 2.5 <= neutral <= 3.5 < happy."""
    level = np.asarray(level, dtype=float)
    return np.where(level < 2.5, EXPRESSIONS.index("sad"),
                    np.where(level > 3.5, EXPRESSIONS.index("happy"),
                             EXPRESSIONS.index("neutral"))).astype(np.int8)


def sample_scene(rng: np.random.Generator, settings: PrepareSettings, size: tuple[int, int],
                 iod: float | None = None) -> Scene:
    """Random per-image conditions (pose, placement, light, blur, noise, sunglasses).

    Parameters
    ----------
    rng : numpy.random.Generator
    settings : PrepareSettings
        Its scene keys (``max_pose_deg``, ``pose_sd_deg``, ``iod_fraction``, ``scale_jitter``,
        ``shift_jitter``, ``light_strength_max``, ``blur_max``, ``noise_max``,
        ``sunglasses_fraction``).
    size : (int, int)
        Image (height, width), px.
    iod : float, optional
        Base inter-ocular distance, px (default ``iod_fraction`` x the smaller side); the face
        size is this x U(1 - scale_jitter, 1 + scale_jitter).

    Returns
    -------
    Scene
    """
    h, w = size
    m, sd = float(settings.max_pose_deg), float(settings.pose_sd_deg)
    # in-plane roll a little narrower than yaw/pitch: people hold their heads upright
    pose = np.clip(rng.normal(0.0, 1.0, 3) * np.array([sd, sd, 0.75 * sd]), -m, m)
    base = float(settings.iod_fraction) * min(h, w) if iod is None else iod
    sj, tj = float(settings.scale_jitter), float(settings.shift_jitter)
    centre = np.array([w / 2, h / 2 + 0.03 * h]) + rng.uniform(-tj, tj, 2) * min(h, w)
    light = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.7, 0.1), 1.0])  # mostly from above
    return Scene(pose=pose, centre=centre, iod=base * rng.uniform(1 - sj, 1 + sj),
                 light=light / np.linalg.norm(light),
                 light_strength=rng.uniform(0.0, float(settings.light_strength_max)),
                 ambient=rng.uniform(0.85, 1.1), blur=rng.uniform(0.2, float(settings.blur_max)),
                 noise=rng.uniform(0.5, float(settings.noise_max)),
                 sunglasses=bool(rng.uniform() < float(settings.sunglasses_fraction)),
                 gaze=rng.uniform(-0.03, 0.03, 2))


def face_box(landmarks: np.ndarray) -> np.ndarray:
    """Face box (x, y, w, h) of landmark sets (..., 68, 2): their bounding box (brows to chin)."""
    lo, hi = landmarks.min(axis=-2), landmarks.max(axis=-2)
    return np.concatenate([lo, hi - lo], axis=-1).astype(np.float32)


def _plan(n: int, rng: np.random.Generator, other_fraction: float):
    """Per-image (expression name or None, level or intensity) for one subject."""
    n_other = int(round(other_fraction * n))
    k = n - n_other
    start = int(rng.integers(len(OTHER_EXPRESSIONS)))
    kinds = [OTHER_EXPRESSIONS[(start + i) % len(OTHER_EXPRESSIONS)] for i in range(n_other)]
    levels = 1.0 + 4.0 * (rng.permutation(k) + rng.uniform(size=k)) / max(k, 1)
    plan = [(None, float(v)) for v in levels] + [(e, float(rng.uniform(0.55, 1.0))) for e in kinds]
    order = rng.permutation(n)
    return [plan[i] for i in order]


def render_one(ident: Identity, expression: str | None, value: float, scene: Scene,
               size: tuple[int, int], background: np.ndarray, rng: np.random.Generator,
               color: bool = False, clean: bool = False,
               speech: tuple[float, float] = (0.0, 0.0)):
    """Render one image of ``ident``: ``expression`` None means ``value`` is a level 1..5,
    otherwise ``value`` is that expression's intensity 0..1; ``speech = (jaw, spread)`` adds a
    viseme on top of the expression, as a mouth caught mid-word: a jaw drop and a lip spread
    (> 0, as in "ee") or rounding (< 0, "oo"), IOD units. Returns (image, landmarks (68, 2))."""
    ex = ident.expressiveness
    if expression is None:
        c = level_controls(np.array([value]), ex)
        happy = max(0.0, (value - 3.0) / 2.0)
    else:
        c = expression_controls(expression, np.array([value]), ex)
        happy = value if expression == "happy" else 0.0
    controls = {k: float(v[0]) for k, v in c.items()}
    controls["jaw_drop"] = controls.get("jaw_drop", 0.0) + float(speech[0])
    controls["corner_out"] = controls.get("corner_out", 0.0) + float(speech[1])
    shape = apply_controls(ident.neutral, controls, ex.asymmetry)
    return render_face(ident, shape, scene, size, background, rng, color=color, clean=clean,
                       happy=happy)


def synthetic_provenance(settings: PrepareSettings) -> Provenance:
    """What the synthetic data set is made from: the ``[prepare]`` keys it depends on
    (:meth:`PrepareSettings.dataset_section`) and the shipped identity shape modes (rebuilt modes
    make it stale)."""
    return Provenance(config={"prepare": settings.dataset_section()},
                      inputs=(shape_modes_path(),))


@stage_threads()
def render_dataset(*, settings: PrepareSettings, rng: np.random.Generator,
                   progress: Callable[..., Iterable] | None = None) -> FaceDataset:
    """Render the synthetic face data set (``emoreact prepare``).

    Parameters
    ----------
    settings : PrepareSettings
        ``subjects`` x ``images_per_subject`` faces of ``image_size`` px (32..1024), the mix
        (module docstring), scene and speech keys; ``augment`` must be 0.
    rng : numpy.random.Generator
        The one source of randomness (stream ``"prepare.faces"``): subject seeds and the split
        come from it; each subject's images come from a stream keyed by its seed, so a person
        looks the same whatever the number of subjects.
    progress : callable, optional
        ``progress(iterable, total=..., desc=..., unit=...)`` (e.g. ``RunContext.progress``).

    Returns
    -------
    FaceDataset
        ``n = subjects * images_per_subject`` rows; landmarks ``(n, 68, 2)`` exact; level NaN for
        the non-continuum classes; the face box is the landmarks' bounding box; its provenance is
        :func:`synthetic_provenance` (``.write(path, seed=...)`` stores it).

    Raises
    ------
    ConfigError
        Settings synthetic faces cannot honour (:meth:`PrepareSettings.check_source`).
    """
    settings.check_source(None)
    n_sub, per = int(settings.subjects), int(settings.images_per_subject)
    size = (int(settings.image_size),) * 2
    color = bool(settings.color)
    model = load_shape_model()
    seeds = rng.integers(0, 2**31 - 1, size=n_sub)
    n = n_sub * per
    images = np.empty((n, *size, 3) if color else (n, *size), np.uint8)
    lms = np.empty((n, 68, 2), np.float32)
    level = np.full(n, np.nan, np.float32)
    label = np.empty(n, np.int8)
    pose = np.empty((n, 3), np.float32)
    glasses = np.empty(n, np.int8)
    subject = np.repeat(np.arange(n_sub, dtype=np.int32), per)
    names = []
    it = range(n_sub)
    if progress is not None:
        it = progress(it, total=n_sub, desc="prepare", unit="subject")
    for s in it:
        ident = make_identity(int(seeds[s]), model, float(settings.glasses_fraction))
        srng = np.random.default_rng([int(seeds[s]), 1])
        # speech: real people talk while they feel, so a share of the faces have the mouth open
        # by an amount unrelated to the level (else a network learns "open mouth = happy", the
        # synthetic faces' only reason to open it, and reads every talker as happy); drawn from a
        # stream of its own so every other draw is unchanged
        speech_rng = np.random.default_rng([int(seeds[s]), 2])
        talk = speech_rng.random(per) < float(settings.speech_fraction)
        jaw = np.where(talk, speech_rng.uniform(0.0, float(settings.speech_max), per), 0.0)
        # the viseme's lip spread/rounding, up to half the jaw range either way
        spread = np.where(talk, speech_rng.uniform(-0.5, 0.5, per) * float(settings.speech_max),
                          0.0)
        for j, (expr, value) in enumerate(_plan(per, srng, float(settings.other_fraction))):
            i = s * per + j
            scene = sample_scene(srng, settings, size)
            bg = draw_background(*size, srng, int(settings.clutter), color)
            images[i], lms[i] = render_one(ident, expr, value, scene, size, bg, srng, color,
                                           speech=(float(jaw[j]), float(spread[j])))
            if expr is None:
                level[i] = value
                label[i] = level_label(value)
            else:
                label[i] = EXPRESSIONS.index(expr)
            pose[i] = scene.pose
            glasses[i] = 2 if scene.sunglasses else ident.glasses
            names.append(f"synthetic/s{s:03d}/{j:03d}")
    split = subject_split(subject, rng, tuple(float(f) for f in settings.split))
    return FaceDataset(
        images=images, landmarks=lms, has_landmarks=np.ones(n, bool), level=level, label=label,
        subject=subject, split=split, pose=pose, glasses=glasses, box=face_box(lms),
        names=np.array(names), markup="ibug68", source="synthetic",
        attrs={"generator": __package__, "subject_seeds": seeds.tolist(),
               "box": "landmark bounding box", "level_nan": "non-continuum classes",
               "mix": {"other_fraction": float(settings.other_fraction),
                       "others": list(OTHER_EXPRESSIONS)}},
        provenance=synthetic_provenance(settings),
    )


def _sequence(controls: dict[str, np.ndarray], ident: Identity, rng: np.random.Generator,
              image_size: int, jitter: float, pose: np.ndarray | None) -> np.ndarray:
    model = load_shape_model()
    t = len(next(iter(controls.values())))
    out = np.empty((t, 68, 2), np.float32)
    iod = _SEQUENCE_IOD_FRACTION * image_size
    for i in range(t):
        shape = apply_controls(ident.neutral, {k: float(v[i]) for k, v in controls.items()},
                               ident.expressiveness.asymmetry)
        if jitter > 0:
            shape = shape + rng.normal(0.0, jitter, shape.shape)
        p = np.zeros(3) if pose is None else np.asarray(pose, dtype=float)[i]
        scene = Scene(pose=p, centre=np.array([image_size / 2, image_size / 2]), iod=iod,
                      light=np.array([0, 0, 1.0]), light_strength=0, ambient=1, blur=0, noise=0)
        out[i] = project(shape, model.depth, scene)
    return out


def expression_landmarks(expression: str, intensity: np.ndarray, rng: np.random.Generator,
                         subject_seed: int = 0, image_size: int = PrepareSettings.image_size,
                         jitter: float = 0.0, pose: np.ndarray | None = None) -> np.ndarray:
    """68-point landmark sequence of one person showing one expression (no rendering).

    Parameters
    ----------
    expression : str
        ``"happy"``, ``"sad"``, ``"neutral"``, ``"angry"``, ``"surprised"``, ``"fearful"`` or
        ``"disgusted"``.
    intensity : ndarray, shape (T,)
        In [0, 1] (0 = that person's neutral face).
    rng : numpy.random.Generator
        Only used for ``jitter``.
    subject_seed : int
        The person (same as the data set's ``attrs["subject_seeds"]`` entries).
    image_size : int
        Frontal face centred in a square of this size (default ``[prepare] image_size``'s), IOD
        = 0.22 * image_size (``[prepare] iod_fraction``'s default).
    jitter : float
        Per-point Gaussian noise, IOD units (default none).
    pose : ndarray, shape (T, 3), optional
        Yaw, pitch, roll in degrees per frame (default frontal).

    Returns
    -------
    ndarray, shape (T, 68, 2), float32
        Pixels, x then y.
    """
    t = np.atleast_1d(np.asarray(intensity, dtype=float))
    if not np.isfinite(t).all() or t.min() < 0 or t.max() > 1:
        raise ConfigError("expression intensities must be finite and within [0, 1]")
    ident = make_identity(subject_seed)
    c = expression_controls(expression, t, ident.expressiveness)
    return _sequence(c, ident, rng, image_size, jitter, pose)


def level_landmarks(levels: np.ndarray, rng: np.random.Generator, subject_seed: int = 0,
                    image_size: int = PrepareSettings.image_size, jitter: float = 0.0,
                    pose: np.ndarray | None = None) -> np.ndarray:
    """68-point landmark sequence of one person following emotion levels (no rendering).

    Parameters
    ----------
    levels : ndarray, shape (T,)
        In [1, 5].
    rng, subject_seed, image_size, jitter, pose
        As in :func:`expression_landmarks`.

    Returns
    -------
    ndarray, shape (T, 68, 2), float32
    """
    levels = np.atleast_1d(np.asarray(levels, dtype=float))
    if not np.isfinite(levels).all() or levels.min() < 1 or levels.max() > 5:
        raise ConfigError("levels must be finite and within [1, 5]")
    ident = make_identity(subject_seed)
    return _sequence(level_controls(levels, ident.expressiveness), ident, rng, image_size,
                     jitter, pose)
