"""The models ``emoreact react`` needs and where each comes from.

emoreact ships one of each in the package (``datasets/models/``, rebuilt bit for bit by
``make models``; provenance in ``datasets/README.md``), so ``emoreact react video.mp4`` works in an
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

Precedence (:func:`resolve_model`): a path given on the command line; else the artefact the
user's own run made under ``<out>``; else the shipped one. One exception keeps real videos read
by a real-face model: an ``<out>/aam.h5`` built from the embedded *synthetic* faces (what
``make reproduce`` makes for the seeds' tables) is not taken by default — it fits real people
poorly — so react uses the shipped real-face AAM unless ``--aam`` names another or the run's AAM
was built from real landmarked faces (``prepare --source pts|imm``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .artefacts import read_header
from .errors import ArtefactError

__all__ = ["MODEL_KINDS", "ModelKind", "ResolvedModel", "resolve_model", "shipped_dir",
           "shipped_path"]


@dataclass(frozen=True)
class ModelKind:
    """One model react loads: its file under ``<out>``, its shipped file and its maker."""

    key: str
    run_file: str
    shipped_file: str
    schema: str
    command: str


MODEL_KINDS: dict[str, ModelKind] = {k.key: k for k in (
    ModelKind("aam", "aam.h5", "aam_real.h5", "emoreact.aam", "emoreact fit-aam"),
    ModelKind("model", "model.h5", "model.h5", "emoreact.model", "emoreact train"),
    ModelKind("trajectories", "trajectories.h5", "trajectories.h5", "emoreact.trajectories",
              "emoreact trajectory build"),
    ModelKind("fk", "xinren_fk.h5", "xinren_fk.h5", "emoreact.xinren_fk",
              "emoreact xinren collect && emoreact xinren fit-fk"),
)}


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
