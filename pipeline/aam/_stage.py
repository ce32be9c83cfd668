"""The ``fit-aam`` stage: build an AAM from a data set's training split (or take a given one),
fit it to every face, and write ``aam.h5`` and ``features.h5``.

:func:`build_and_fit` works on a :class:`~..dataset.FaceDataset` in memory and returns an
:class:`AAMFit`, which writes the artefacts (:meth:`AAMFit.write`) and says what happened
(:meth:`AAMFit.summary`). :class:`FitAAMPaths` is the command's view of the files: where they are,
and whether a current ``aam.h5`` / ``features.h5`` lets it skip the build or the whole stage.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..artefacts import is_current, write_artefact
from ..errors import ConfigError, InputError
from ..registry import ARTEFACTS
from ..threads import stage_threads
from ._algorithms import ALGORITHMS
from ._build import build_aam
from ._detect import init_shape_from_box
from ._features import shape_features
from ._figures import model_figure, overlay_figure
from ._fit import fit_aam
from ._metrics import nme
from ._model import AAM, load_aam, save_aam
from ._procrustes import align_similarity, apply_similarity
from ._settings import FitAAMSettings

if TYPE_CHECKING:
    from ..dataset import FaceDataset

__all__ = ["AAMFit", "FitAAMPaths", "build_and_fit", "fit_plan"]

#: figures written beside ``aam.h5`` and ``features.h5``
MODEL_PNG = "aam_model.png"
OVERLAY_PNG = "aam_fits.png"

Progress = Callable[..., Iterable]


def fit_plan(model: AAM, settings: FitAAMSettings) -> list[dict[str, Any]] | None:
    """The fit plan of ``settings.algorithm`` for ``model`` (None: the model's measured plan).

    One name is used at every scale; a comma-separated list gives one per scale.

    Raises
    ------
    ConfigError
        The wrong number of names, or an algorithm whose tables the model lacks.
    """
    names = settings.plan_names()
    if names is None:
        return None
    if len(names) == 1:
        names = names * len(model.scales)
    if len(names) != len(model.scales):
        raise ConfigError(f"--algorithm: give one algorithm or one per scale ({len(model.scales)}), "
                          f"got {settings.algorithm!r}")
    for name, level in zip(names, model.workspace.levels):
        try:
            ALGORITHMS[name].check(level)      # checked before any fit, not at the first one
        except ConfigError as exc:
            raise ConfigError(f"--algorithm {settings.algorithm}: {exc}") from None
    return [{"algorithm": a, "iterations": ALGORITHMS[a].iterations(settings)} for a in names]


def _aligned(model: AAM, lm: np.ndarray) -> np.ndarray:
    """Fitted shapes ``(n, P, 2)`` aligned to the model's unit-norm mean (NaN rows stay NaN)."""
    out = np.full(lm.shape, np.nan)
    ok = np.isfinite(lm).all(axis=(1, 2))
    if ok.any():
        mean = np.broadcast_to(model.mean_shape, lm[ok].shape)
        A, t = align_similarity(lm[ok], mean)
        out[ok] = apply_similarity(A, t, lm[ok].astype(np.float64))
    return out


@dataclass
class AAMFit:
    """The result of :func:`build_and_fit`: the model and its fit to every face of a data set.

    Attributes
    ----------
    model : AAM
    built : bool
        Whether the model was built here (:meth:`write` then writes ``aam.h5`` and its figure).
    settings : FitAAMSettings
    dataset : FaceDataset
        The faces fitted.
    plan : list of dict or None
        The plan the faces were fitted with when ``settings.algorithm`` is not ``auto``.
    arrays : dict of str to ndarray
        The ``features.h5`` datasets, one row per face: ``landmarks`` (n, P, 2) px, ``b_s``
        (n, ks), ``c`` (n, kc), ``features`` (n, F) with ``feature_names``, ``aligned``
        (n, P, 2) model frame, ``residual``, ``converged``, ``detected``, ``iterations``,
        ``time_ms``, ``detect_ms``, ``box`` (n, 4) px, ``nme`` and the data set's ``level``,
        ``label``, ``subject``, ``split``. Rows without a detected face are NaN.
    feature_names : list of str
    errors : ndarray, shape (n,) float64
        NME of each fit against the data set's landmarks (NaN where there are none; stored as
        ``nme`` in float32).
    rng_figure : numpy.random.Generator or None
        Draws the model figure's example faces (a copy is used: every write draws the same).
    features_path : Path or None
        Where :meth:`write` put ``features.h5``.
    """

    model: AAM
    built: bool
    settings: FitAAMSettings
    dataset: FaceDataset
    plan: list[dict[str, Any]] | None
    arrays: dict[str, np.ndarray]
    feature_names: list[str]
    errors: np.ndarray
    rng_figure: np.random.Generator | None = field(default=None, repr=False)
    features_path: Path | None = None

    @property
    def n(self) -> int:
        return int(self.arrays["detected"].size)

    def write(self, aam_path: str | Path, features_path: str | Path, *, seed: int | None = None,
              inputs: Iterable[str | Path] = ()) -> list[Path]:
        """Write ``aam.h5`` (if the model was built here) with ``aam_model.png`` beside it, then
        ``features.h5`` with ``aam_fits.png`` beside it.

        Parameters
        ----------
        aam_path : path
            Where the model goes; a given model's file (recorded as an input of ``features.h5``).
        features_path : path
        seed : int, optional
            The run's seed (recorded).
        inputs : iterable of path
            The data set's file(s), recorded as inputs of both artefacts.

        Returns
        -------
        list of Path
        """
        aam_path, features_path = Path(aam_path), Path(features_path)
        inputs = list(inputs)
        written = []
        if self.built:
            written.append(save_aam(aam_path, self.model,
                                    config={"fit_aam": self.settings.build_config()},
                                    seed=seed, inputs=inputs))
            if self.rng_figure is not None:
                written.append(model_figure(self.model, aam_path.with_name(MODEL_PNG),
                                            copy.deepcopy(self.rng_figure)))
        a, ds = self.arrays, self.dataset
        written.append(write_artefact(
            features_path, ARTEFACTS["features"], a,
            attrs={"feature_names": self.feature_names, "markup": ds.markup,
                   "plan": self.plan or self.model.plan, "n_points": self.model.n_points},
            units={"landmarks": "px", "time_ms": "ms", "detect_ms": "ms", "box": "px",
                   "aligned": "unit-norm model frame"},
            config={"fit_aam": self.settings.as_config()}, seed=seed,
            inputs=[*inputs, aam_path]))
        written.append(self._overlay(features_path.with_name(OVERLAY_PNG)))
        self.features_path = features_path
        return written

    def _overlay(self, path: Path) -> Path:
        """Fits on up to ``overlay_faces`` test faces (all faces if there is no test split)."""
        ds, a, P = self.dataset, self.arrays, self.model.n_points
        test = ds.indices("test")
        show = test if test.size else np.arange(self.n)
        show = show[: int(self.settings.overlay_faces)]
        errs = self.errors
        titles = [f"{'ok' if a['converged'][i] else ('fail' if a['detected'][i] else 'no face')} "
                  f"{'' if np.isnan(errs[i]) else f'{errs[i]:.3f}'}" for i in show]
        ref = ds.landmarks[show] if ds.has_landmarks.any() and ds.n_points == P else None
        if ref is not None:
            ref = np.where(ds.has_landmarks[show][:, None, None], ref, np.nan)
        return overlay_figure(ds.images[show], a["landmarks"][show], ref, titles, path)

    def summary(self) -> str:
        """One line: faces, detections, convergence, median fit time, test NME, the file."""
        a, n = self.arrays, self.n
        detected, errs = a["detected"], self.errors
        ms = float(np.nanmedian(a["time_ms"])) if detected.any() else float("nan")
        msg = (f"fit-aam: {n} faces, {detected.sum()} detected, {a['converged'].sum()} converged, "
               f"{ms:.2f} ms/fit (median)")
        te = np.isin(np.arange(n), self.dataset.indices("test")) & np.isfinite(errs)
        if te.any():
            msg += f"; test NME mean {np.nanmean(errs[te]):.4f} median {np.nanmedian(errs[te]):.4f}"
        return msg + (f" -> {self.features_path}" if self.features_path else "")

    def warnings(self) -> list[str]:
        """Things the user should know (images without a face)."""
        missed = int((~self.arrays["detected"]).sum())
        if not missed:
            return []
        return [f"no face found in {missed} of {self.n} images (rows flagged detected=False)"]


def _build(dataset: FaceDataset, settings: FitAAMSettings, rng: np.random.Generator,
           progress: Progress, log: Callable[[str], None]) -> AAM:
    """The model of the data set's landmarked training faces; its plan and quality threshold
    are measured on the validation faces as they are, not on augmented copies of them
    (``prepare --augment``)."""
    from ..augment import augmented_rows

    ds = dataset
    train = ds.indices("train")
    train = train[ds.has_landmarks[train]]
    if train.size < 3:
        raise InputError(f"needs at least 3 landmarked training faces to build an AAM, "
                         f"found {train.size}")
    val = ds.indices("val")
    val = val[ds.has_landmarks[val] & ~augmented_rows(ds.names[val])]
    model = build_aam(ds.images[train], ds.landmarks[train], settings, rng,
                      val_images=ds.images[val] if val.size else None,
                      val_landmarks=ds.landmarks[val] if val.size else None,
                      progress=lambda it: progress(it, desc="aam build"), log=log)
    model.meta["markup"] = ds.markup
    model.meta["source"] = ds.source    # react takes a run's AAM by default only if not synthetic
    return model


def _identity(it: Iterable, **_: Any) -> Iterable:
    return it


@stage_threads()
def build_and_fit(*, dataset: FaceDataset, settings: FitAAMSettings,
                  rng_build: np.random.Generator, rng_figure: np.random.Generator | None = None,
                  model: AAM | None = None, progress: Progress | None = None,
                  log: Callable[[str], None] | None = None) -> AAMFit:
    """Build an AAM from ``dataset``'s landmarked training faces (unless ``model`` is given) and
    fit it to every face: Haar detection, the box template's initial shape (seed 000 §2.B), the
    coarse-to-fine fit (Equ. 1-7), the shape features of the fitted landmarks.

    Parameters
    ----------
    dataset : FaceDataset
    settings : FitAAMSettings
    rng_build : numpy.random.Generator
        The build's draws (stream ``"fit_aam.build"``); unused with ``model``.
    rng_figure : numpy.random.Generator, optional
        The model figure's example faces (stream ``"fit_aam.figure"``); None draws no figure.
    model : AAM, optional
        Fit with this model instead of building one.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)`` wraps the loops (a progress bar).
    log : callable, optional
        Receives the build's one-line notes.

    Returns
    -------
    AAMFit

    Raises
    ------
    InputError
        Too few landmarked training faces, or a given model with another point count than the
        data set's landmarks.
    ConfigError
        ``settings.algorithm`` does not suit the model (:func:`fit_plan`).
    """
    progress = progress or _identity
    log = log or (lambda m: None)
    ds = dataset
    built = model is None
    if model is None:
        model = _build(ds, settings, rng_build, progress, log)
    elif ds.has_landmarks.any() and model.n_points != ds.n_points:
        raise InputError(f"the data set has {ds.n_points}-point landmarks, but the AAM has "
                         f"{model.n_points} points")
    plan = fit_plan(model, settings)
    n, P = ds.n, model.n_points
    lm = np.full((n, P, 2), np.nan, np.float32)
    b_s = np.full((n, model.n_shape), np.nan, np.float32)
    c = np.full((n, model.n_appearance), np.nan, np.float32)
    residual = np.full(n, np.nan, np.float32)
    converged = np.zeros(n, bool)
    detected = np.zeros(n, bool)
    iterations = np.zeros(n, np.int32)
    time_ms = np.full(n, np.nan, np.float32)
    det_ms = np.full(n, np.nan, np.float32)
    boxes = np.full((n, 4), np.nan, np.float32)
    detector = model.detector
    workspace = model.workspace
    for i in progress(range(n), desc="aam fit", total=n):
        img = ds.images[i]
        t0 = time.perf_counter()
        found = detector(img)
        det_ms[i] = (time.perf_counter() - t0) * 1e3
        if len(found) == 0:
            continue
        detected[i] = True
        boxes[i] = found[0]
        r = fit_aam(model, img, init_shape_from_box(model, found[0]), plan=plan,
                    workspace=workspace)
        lm[i], b_s[i], c[i] = r.landmarks, r.b_s, r.c
        residual[i], converged[i], iterations[i], time_ms[i] = (r.residual, r.converged,
                                                                r.iterations, r.time_ms)
    aligned = _aligned(model, lm)
    if P == 68:
        features, names = shape_features(lm)
    else:  # no spline layout for other markups: the aligned shape is the descriptor
        features = aligned.reshape(n, -1)
        names = [f"{a}{j}" for j in range(P) for a in ("x", "y")]
    errs = np.full(n, np.nan)
    ok = detected & ds.has_landmarks
    if ok.any() and ds.n_points == P:
        errs[ok] = nme(lm[ok], ds.landmarks[ok])
    arrays = {
        "landmarks": lm, "b_s": b_s, "c": c, "features": features.astype(np.float32),
        "aligned": aligned.astype(np.float32), "residual": residual, "converged": converged,
        "detected": detected, "iterations": iterations, "time_ms": time_ms,
        "detect_ms": det_ms, "box": boxes,
        "level": ds.level, "label": ds.label, "subject": ds.subject, "split": ds.split,
        "nme": errs.astype(np.float32),
    }
    return AAMFit(model=model, built=built, settings=settings, dataset=ds, plan=plan,
                  arrays=arrays, feature_names=list(names), errors=errs, rng_figure=rng_figure)


@dataclass(frozen=True)
class FitAAMPaths:
    """The files of one ``fit-aam`` run.

    Attributes
    ----------
    data : Path
        The data set (``dataset.h5``).
    aam : Path
        The model: the given one (``model_given``) or where the built one goes.
    features : Path
    model_given : bool
        Fit with the model at ``aam`` rather than building one.
    """

    data: Path
    aam: Path
    features: Path
    model_given: bool = False

    @classmethod
    def resolve(cls, out: str | Path, *, data: str | Path | None = None,
                model: str | Path | None = None,
                features: str | Path | None = None) -> FitAAMPaths:
        """The default layout under output folder ``out``: ``<out>/dataset.h5`` ->
        ``<out>/aam.h5`` and ``features.h5`` beside the data set (``<out>`` unless ``data`` is
        given)."""
        data_path = Path(data) if data else ARTEFACTS["dataset"].path(out)
        feats = (Path(features) if features
                 else ARTEFACTS["features"].path(data_path.parent if data else out))
        return cls(data=data_path, aam=Path(model) if model else ARTEFACTS["aam"].path(out),
                   features=feats, model_given=bool(model))

    def read_dataset(self) -> FaceDataset:
        """The data set.

        Raises
        ------
        InputError
            No such file.
        """
        from ..dataset import read_dataset

        if not self.data.is_file():
            raise InputError(f"{self.data}: no such data set (run 'emoreact prepare' first, or "
                             "give --data)")
        return read_dataset(self.data)

    def reusable_model(self, settings: FitAAMSettings, *, seed: int | None,
                       force: bool = False) -> AAM | None:
        """The model to fit with without building: the given one, or an ``aam.h5`` made from
        the same data, build settings and seed (unless ``force``); None means build one."""
        if self.model_given:
            return load_aam(self.aam)
        if not force and is_current(self.aam, ARTEFACTS["aam"],
                                    {"fit_aam": settings.build_config()}, inputs=[self.data],
                                    seed=seed):
            return load_aam(self.aam)
        return None

    def features_current(self, settings: FitAAMSettings, *, seed: int | None) -> bool:
        """Whether ``features.h5`` was made from this data set, model file, settings and seed."""
        return is_current(self.features, ARTEFACTS["features"],
                          {"fit_aam": settings.as_config()}, inputs=[self.data, self.aam],
                          seed=seed)
