"""The models ``emoreact react`` needs and where each comes from.

emoreact ships one of each in the package (``datasets/models/``, rebuilt bit for bit by
``make models`` on a CPU with the same float kernels, to within rounding on another; provenance
in ``datasets/README.md``), so ``emoreact react video.mp4`` works in an
empty folder:

=================  ===================  ==================  =====================================
key                run file (``<out>``)  shipped file         made by
=================  ===================  ==================  =====================================
``aam``            ``aam.h5``           ``aam_real.h5``     ``emoreact fit-aam`` (the shipped one
                                                            from the 140 real faces)
``model``          ``model.h5``         ``model.h5``        ``emoreact train``
``trajectories``   ``trajectories.h5``  ``trajectories.h5`` ``emoreact trajectory build``
``fk``             ``xinren_fk.h5``     ``xinren_fk.h5``    ``emoreact xinren collect && fit-fk``
=================  ===================  ==================  =====================================

Three more models are optional (:data:`OPTIONAL_MODEL_KINDS`, :func:`resolve_optional`): the
expression classifier (``classifier``: ``<out>/classifier.h5``, made by ``emoreact classify
train``), the mobile base's policy (``policy``: ``<out>/policy.h5``, ``emoreact policy
train``) and the body-gesture LSTM (``gestures``: ``<out>/gestures.h5``, ``emoreact gestures
train``). None is shipped (a shipped classifier's rebuild would cost minutes), so without a given
file or the run's own react simply has no expression classes or base plan. The gesture model is
used only when asked for (:data:`ON_REQUEST`: ``react --gestures [FILE]``; its pose estimation
costs ~17 ms a frame, more than the rest of the perception), never because the run has one.

Precedence (:func:`resolve_model`): a path given on the command line; else the artefact the
user's own run made under ``<out>``; else the shipped one. One exception keeps real videos read
by a real-face model: an ``<out>/aam.h5`` built from the embedded *synthetic* faces (what
``make reproduce`` makes for the seeds' tables) is not taken by default — it fits real people
poorly — so react uses the shipped real-face AAM unless ``--aam`` names another or the run's AAM
was built from real landmarked faces (``prepare --source pts|imm``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from .artefacts import read_header
from .config import resource_path
from .errors import ArtefactError, InputError
from .registry import ARTEFACTS, ArtefactKind

__all__ = ["MODEL_KINDS", "ON_REQUEST", "OPTIONAL_MODEL_KINDS", "RECIPE", "ModelKind", "ResolvedModel",
           "build_shipped_models", "real_faces_config", "resolve_model", "resolve_optional",
           "shipped_dir", "shipped_path"]


@dataclass(frozen=True)
class ModelKind:
    """One model react loads: its artefact kind (file under ``<out>``, schema, maker) and its
    shipped file.

    Attributes
    ----------
    key : str
        react's name for it (also its option: ``--aam``, ``--model``, ...).
    artefact : ArtefactKind
        The registry entry (:data:`emoreact.pipeline.registry.ARTEFACTS`).
    shipped_file : str
        Its file in ``datasets/models/``.
    command : str
        The command chain that makes the run's own file from nothing.
    """

    key: str
    artefact: ArtefactKind
    shipped_file: str
    command: str

    @property
    def run_file(self) -> str:
        return self.artefact.file

    @property
    def schema(self) -> str:
        return self.artefact.schema


MODEL_KINDS: dict[str, ModelKind] = {k.key: k for k in (
    ModelKind("aam", ARTEFACTS["aam"], "aam_real.h5", ARTEFACTS["aam"].command),
    ModelKind("model", ARTEFACTS["model"], "model.h5", ARTEFACTS["model"].command),
    ModelKind("trajectories", ARTEFACTS["trajectories"], "trajectories.h5",
              ARTEFACTS["trajectories"].command),
    ModelKind("fk", ARTEFACTS["xinren_fk"], "xinren_fk.h5",
              f"{ARTEFACTS['xinren_samples'].command} && {ARTEFACTS['xinren_fk'].command}"),
)}


#: models react uses when it finds one (given, else the run's own); none is shipped
OPTIONAL_MODEL_KINDS: dict[str, ModelKind] = {k.key: k for k in (
    ModelKind("classifier", ARTEFACTS["classifier"], "", ARTEFACTS["classifier"].command),
    ModelKind("policy", ARTEFACTS["policy"], "", ARTEFACTS["policy"].command),
    ModelKind("gestures", ARTEFACTS["gestures"], "", ARTEFACTS["gestures"].command),
)}
#: optional models used only when asked for (``given``), the run's own file not by itself
ON_REQUEST = frozenset({"gestures"})


@dataclass(frozen=True)
class ResolvedModel:
    """A model file and where it came from: ``"given"``, ``"run"`` (under ``<out>``) or
    ``"shipped"``."""

    path: Path
    origin: str


def shipped_dir() -> Path:
    """The folder of the shipped models (``emoreact.datasets`` ``models/``)."""
    return Path(__file__).resolve().parent.parent / "datasets" / "models"


def shipped_path(key: str) -> Path:
    """The shipped file of model ``key`` (see :data:`MODEL_KINDS`)."""
    return shipped_dir() / MODEL_KINDS[key].shipped_file


def _built_from_real_faces(path: Path) -> bool:
    """Whether an ``aam.h5`` was built from a real data set (its ``meta["source"]``)."""
    try:
        meta = read_header(path)["attrs"].get("meta") or {}
    except ArtefactError:
        return True                   # let the loader report what is wrong with it
    return not isinstance(meta, dict) or str(meta.get("source", "synthetic")) != "synthetic"


def resolve_model(key: str, *, out: Path, given: str | Path | None = None) -> ResolvedModel:
    """The file react loads for model ``key`` (precedence in the module docstring).

    Raises
    ------
    ArtefactError
        A given path that is not a file, or no model at all (names the command that makes one).
    """
    kind = MODEL_KINDS[key]
    if given:
        p = Path(given)
        if not p.is_file():
            raise ArtefactError(f"{p}: missing (check --{key}, or make one with `{kind.command}`)")
        return ResolvedModel(p, "given")
    run = Path(out) / kind.run_file
    if run.is_file() and (key != "aam" or _built_from_real_faces(run)):
        return ResolvedModel(run, "run")
    shipped = shipped_path(key)
    if shipped.is_file():
        return ResolvedModel(shipped, "shipped")
    if run.is_file():
        return ResolvedModel(run, "run")
    raise ArtefactError(f"{run}: missing (make it with `{kind.command}`; the package's shipped "
                        f"{shipped.name} is absent too)")


def resolve_optional(key: str, *, out: Path, given: str | Path | None = None
                     ) -> ResolvedModel | None:
    """The file react loads for optional model ``key`` (:data:`OPTIONAL_MODEL_KINDS`): a given
    path, else the run's own ``<out>/<file>``, else None (nothing is shipped).

    ``given=True`` asks for the run's own file (``react --gestures`` without a file); a key of
    :data:`ON_REQUEST` without ``given`` is None whether or not the run has one.

    Raises
    ------
    ArtefactError
        A given path that is not a file; ``given=True`` and no run's own file.
    """
    kind = OPTIONAL_MODEL_KINDS[key]
    run = Path(out) / kind.run_file
    if given is True:
        if not run.is_file():
            raise ArtefactError(f"{run}: missing (give --{key} FILE, or make it with "
                                f"`{kind.command}`)")
        return ResolvedModel(run, "run")
    if given:
        p = Path(given)
        if not p.is_file():
            raise ArtefactError(f"{p}: missing (check --{key}, or make one with `{kind.command}`)")
        return ResolvedModel(p, "given")
    if key in ON_REQUEST:
        return None
    return ResolvedModel(run, "run") if run.is_file() else None


# ------------------------------------------------------------------ rebuilding the shipped models

#: the stage commands that make the shipped models, run in a scratch folder with the default
#: seed; "real" runs with configs/real_faces.toml over the defaults ({faces} is the folder of the
#: 140 real landmarked faces)
RECIPE: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("synthetic", ("prepare",)),
    ("synthetic", ("fit-aam",)),
    ("synthetic", ("train",)),
    ("synthetic", ("trajectory", "build", "--level-step", "0.5", "--no-plots")),
    ("synthetic", ("xinren", "collect")),
    ("synthetic", ("xinren", "fit-fk")),
    ("real", ("prepare", "--source", "pts", "{faces}")),
    ("real", ("fit-aam",)),
)
#: shipped file -> (scratch run, file the recipe leaves there)
PRODUCTS = {k.shipped_file: ("real" if k.key == "aam" else "synthetic", k.run_file)
            for k in MODEL_KINDS.values()}


def real_faces_config() -> Path:
    """``configs/real_faces.toml``: the overlay the shipped real-face AAM is built with."""
    return resource_path("real_faces.toml")


def build_shipped_models(*, faces: Path, dest: Path, workdir: Path | None = None,
                         echo=lambda m: None) -> list[Path]:
    """Run :data:`RECIPE` in a scratch folder and copy the four models into ``dest``.

    Every step is the ordinary ``emoreact`` command (the program, as ``make models`` would run
    it) in its own process, with single-threaded BLAS (the shipped files are compared bit for bit
    with rebuilds); the synthetic and the real scratch runs' chains run side by side. Returns the
    written files.

    Raises
    ------
    InputError
        ``faces`` is not a folder of landmarked images, or a step failed (its last error line).
    """
    faces = Path(faces)
    if not faces.is_dir() or not any(faces.glob("*.pts")):
        raise InputError(f"{faces}: no folder of images with .pts landmark files (the shipped "
                         "real-face model is built from ../shared/faces/images)")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        runs = {"synthetic": Path(tmp) / "synthetic", "real": Path(tmp) / "real"}

        def chain(run: str) -> None:
            for name, args in RECIPE:
                if name != run:
                    continue
                cmd = [sys.executable, "-m", "emoreact.cli.main", "--quiet", "--out", str(runs[run])]
                if run == "real":
                    cmd += ["--config", str(real_faces_config())]
                cmd += [a.format(faces=faces) for a in args]
                echo(" ".join(["emoreact", *cmd[3:]]))
                r = subprocess.run(cmd, env=env, capture_output=True, text=True)
                if r.returncode:
                    last = (r.stderr.strip().splitlines() or ["(no message)"])[-1]
                    raise InputError(f"building the shipped models: `emoreact {' '.join(args)}` "
                                     f"failed: {last}")

        # the two scratch runs share nothing, so they run side by side (each step single-threaded:
        # on 2 cores the rebuild takes the longer chain's time, not the sum)
        with ThreadPoolExecutor(max_workers=2) as pool:
            for job in [pool.submit(chain, run) for run in runs]:
                job.result()
        dest.mkdir(parents=True, exist_ok=True)
        written = []
        for name, (run, file) in PRODUCTS.items():
            target = dest / name
            shutil.copyfile(runs[run] / file, target.with_suffix(".h5.partial"))
            os.replace(target.with_suffix(".h5.partial"), target)
            written.append(target)
    return written
