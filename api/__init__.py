"""emoreact's Python API: the stages the ``emoreact`` command runs, callable from Python.

    import emoreact

    models = emoreact.load_models()                     # the run's models, else the shipped ones
    reaction = emoreact.react_video("talk.mp4", models=models)
    reaction.write("outputs/react/talk")                # annotated.mp4, level.png, frames.csv, reaction.h5
    print(reaction.summary())

    faces = emoreact.fit_faces(image, models)           # every face: Haar box + AAM landmarks
    levels = emoreact.read_levels(faces.landmarks, models)   # 1 (very sad) .. 3 .. 5 (very happy)
    gesture = emoreact.build_gesture(4.5, models)       # HOAP-3 trajectory, RNEA-verified
    assert gesture.report.ok

Every stage is a keyword-only function of :mod:`emoreact.pipeline` taking typed settings (one
frozen dataclass per ``configs/default.toml`` section, e.g. :class:`ReactSettings`) and returning
a result that writes its own artefact; the README's "Architecture" section lists them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .pipeline import (ArtefactError, ConfigError, EmoreactError, InputError, LimitViolation,
                       NoFaceError, __version__)
from .pipeline.registry import ARTEFACTS

if TYPE_CHECKING:
    import numpy as np

    from .pipeline.react import (ModelFiles, Reaction, ReactionModels, ReactSettings,
                                 react_video, reaction_folder)

#: names of :mod:`emoreact.pipeline.react` this package re-exports, imported on first use: the
#: ``emoreact`` command imports this package before it can catch Ctrl-C or print a one-line
#: error, and react's modules (OpenCV, h5py, the fitter, the robots) are most of its start-up
#: (numpy too is imported only inside the functions here, for the same reason)
_FROM_REACT = ("ModelFiles", "Reaction", "ReactionModels", "ReactSettings", "react_video",
               "reaction_folder")


def __getattr__(name: str):
    if name in _FROM_REACT:
        from .pipeline import react

        value = getattr(react, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'emoreact' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_FROM_REACT))

__all__ = [
    "__version__", "ARTEFACTS", "ArtefactError", "ConfigError", "EmoreactError", "Faces",
    "InputError", "LimitViolation", "ModelFiles", "NoFaceError", "Reaction", "ReactionModels",
    "ReactSettings", "build_gesture", "fit_faces", "load_models", "react_video", "read_levels",
    "reaction_folder",
]


def load_models(*, out: str | Path = "outputs", aam: str | Path | None = None,
                model: str | Path | None = None, trajectories: str | Path | None = None,
                fk: str | Path | None = None) -> ReactionModels:
    """The four models ``emoreact react`` uses: a path given here, else the run's own artefact
    under ``out``, else the model shipped in the package (see ``emoreact models``).

    Returns
    -------
    ReactionModels
        ``.aam``, ``.emotion``, ``.library`` (HOAP-3 gestures), ``.robot``, ``.fk`` (XIN-REN)
        and ``.files`` (where each came from).
    """
    from .pipeline.react import ReactionModels

    return ReactionModels.load(out=out, aam=aam, model=model, trajectories=trajectories, fk=fk)


@dataclass(frozen=True)
class Faces:
    """Faces found in one image.

    Attributes
    ----------
    boxes : ndarray, shape (k, 4) float32
        Haar boxes ``x, y, w, h``, px, largest first.
    landmarks : ndarray, shape (k, 68, 2) float64
        The AAM's fitted landmarks per face, px (iBUG 68-point markup).
    residual : ndarray, shape (k,)
        Texture residual of each fit (0 perfect, ~1 noise).
    converged : ndarray, shape (k,) bool
        Residual under the model's calibrated quality threshold.
    """

    boxes: np.ndarray
    landmarks: np.ndarray
    residual: np.ndarray
    converged: np.ndarray

    def __len__(self) -> int:
        return int(self.boxes.shape[0])


def fit_faces(image: np.ndarray, models: ReactionModels, *, boxes: np.ndarray | None = None
              ) -> Faces:
    """Detect faces (OpenCV's Haar cascade) and fit the AAM to each (seed 000 §2, Equ. 6-7).

    One image at a time, every face, from its Haar box; :func:`react_video` instead tracks
    the largest face through a video (fits start from the previous frame, on a crop).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3) uint8
        Grey or BGR.
    models : ReactionModels
        From :func:`load_models` (its ``aam`` is used).
    boxes : ndarray, shape (k, 4), optional
        Face boxes to fit instead of detecting them.
    """
    import numpy as np

    from .pipeline.aam import fit_aam, init_shape_from_box

    img = np.asarray(image)
    # the cascade parameters the model was built and calibrated with
    found = (models.aam.detector(img) if boxes is None
             else np.asarray(boxes, np.float32).reshape(-1, 4))
    fits = [fit_aam(models.aam, img, init_shape_from_box(models.aam, b)) for b in found]
    P = models.aam.n_points
    return Faces(boxes=found.astype(np.float32),
                 landmarks=(np.stack([f.landmarks for f in fits]).astype(np.float64) if fits
                            else np.zeros((0, P, 2))),
                 residual=np.array([f.residual for f in fits], dtype=np.float64),
                 converged=np.array([f.converged for f in fits], dtype=bool))


def read_levels(landmarks: np.ndarray, models: ReactionModels, *,
                baseline: np.ndarray | None = None, baseline_estimator: str = "mode"
                ) -> np.ndarray:
    """The emotion level of each face from its landmarks (seed 000 §3 features, §4 network).

    Parameters
    ----------
    landmarks : ndarray, shape (n, 68, 2) or (68, 2)
        Fitted (or any 68-point iBUG) landmarks, px.
    models : ReactionModels
        Its ``emotion`` network is used.
    baseline : ndarray, shape (F,), optional
        For a network trained relative to each person's neutral (``subject_baseline =
        "median"``): that person's neutral features; default estimated from these faces (pass
        all the faces of ONE person) by ``baseline_estimator``, as react does.
    baseline_estimator : {"mode", "median"}
        :func:`emoreact.pipeline.emotion.person_baseline` (react's ``[react]
        baseline_estimator``); not used when ``baseline`` is given or the network has none.

    Returns
    -------
    ndarray, shape (n,)
        Levels in [1, 5]: 1 very sad, 3 neutral, 5 very happy.
    """
    import numpy as np

    from .pipeline.aam import shape_features

    lm = np.asarray(landmarks, dtype=np.float32)
    feats, names = shape_features(lm[None] if lm.ndim == 2 else lm)
    if baseline is None and getattr(models.emotion, "baseline", "none") == "median":
        from .pipeline.emotion import person_baseline

        baseline = person_baseline(feats, baseline_estimator)
    kw = {} if baseline is None else {"baseline": baseline}
    return np.asarray(models.emotion.predict(feats, list(names), **kw), dtype=np.float64)


def build_gesture(level: float, models: ReactionModels):
    """The HOAP-3 gesture for an emotion level (seed 000 §4: sad below the neutral band, happy
    above, its duration from the level), rebuilt from the library's teacher demonstrations and
    verified against joint, velocity and RNEA torque limits.

    Returns
    -------
    Trajectory
        ``kind``, ``duration``, ``t`` (n,), ``q``/``qd``/``qdd``/``tau`` (n, nv) and ``report``
        (``report.ok``, margins per joint).
    """
    return models.library.at_level(float(level), robot=models.robot)
