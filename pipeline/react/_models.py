"""The four models a reaction needs, found (:class:`ModelFiles`) and loaded once
(:class:`ReactionModels`), so many videos can share them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..models import MODEL_KINDS, ResolvedModel, resolve_model

__all__ = ["ModelFiles", "ReactionModels"]


@dataclass(frozen=True)
class ModelFiles:
    """Where each model comes from (see :func:`emoreact.pipeline.models.resolve_model`).

    Attributes
    ----------
    aam, model, trajectories, fk : ResolvedModel
        Path and origin (``"given"``, ``"run"`` or ``"shipped"``) of the real-face AAM, the
        emotion network, the HOAP-3 gesture library and the XIN-REN FK model.
    """

    aam: ResolvedModel
    model: ResolvedModel
    trajectories: ResolvedModel
    fk: ResolvedModel

    @classmethod
    def resolve(cls, *, out: str | Path = "outputs", aam: str | Path | None = None,
                model: str | Path | None = None, trajectories: str | Path | None = None,
                fk: str | Path | None = None) -> "ModelFiles":
        """Given paths first, then the run's own artefacts under ``out``, then the shipped ones.

        Raises
        ------
        ArtefactError
            A given path that is not a file, or no model of a kind at all.
        """
        given = {"aam": aam, "model": model, "trajectories": trajectories, "fk": fk}
        return cls(**{k: resolve_model(k, out=Path(out), given=g) for k, g in given.items()})

    def items(self) -> list[tuple[str, ResolvedModel]]:
        return [(k, getattr(self, k)) for k in MODEL_KINDS]

    @property
    def paths(self) -> list[Path]:
        return [r.path for _, r in self.items()]

    def xinren_settings(self, current=None):
        """The ``[xinren]`` settings the FK model was fitted with, over ``current`` (so the
        simulated robot face that plays the servos is the one the model learned).

        Parameters
        ----------
        current : XinrenSettings, optional
            The run's settings (default ``XinrenSettings()``); used where the FK artefact
            stores none.
        """
        from ..xinren import XinrenSettings, fitted_settings

        return fitted_settings(self.fk.path, XinrenSettings() if current is None else current)

    def load(self, *, xinren=None) -> "ReactionModels":
        """Load the four models (and the HOAP-3 robot the library was built for).

        Parameters
        ----------
        xinren : XinrenSettings, optional
            The run's ``[xinren]`` settings, under the FK model's stored ones.

        Raises
        ------
        ArtefactError
            A model file of the wrong kind or version, or a network whose inputs are not the
            AAM's features.
        """
        from .. import aam as A
        from .. import hoap3 as H
        from .. import xinren as X
        from ..emotion import load_emotion_model

        net = load_emotion_model(self.model.path)
        net.check_layout(list(A.FEATURE_NAMES))
        library = H.load_library(self.trajectories.path)
        return ReactionModels(files=self, aam=A.load_aam(self.aam.path), emotion=net,
                              library=library, robot=H.library_robot(library),
                              fk=X.load_fk(self.fk.path),
                              xinren=self.xinren_settings(xinren))


@dataclass(frozen=True)
class ReactionModels:
    """Everything :func:`react_video` reads besides the video.

    Attributes
    ----------
    files : ModelFiles
    aam : AAM
    emotion : EmotionModel
    library : TrajectoryLibrary
    robot : emoreact.pipeline.hoap3.Robot
        The HOAP-3 workspace (Pinocchio model and data) the library was built for.
    fk : FKModel
    xinren : XinrenSettings
        The simulated XIN-REN face the FK model was fitted on.
    """

    files: ModelFiles
    aam: object
    emotion: object
    library: object
    robot: object
    fk: object
    xinren: object

    @classmethod
    def load(cls, *, out: str | Path = "outputs", aam: str | Path | None = None,
             model: str | Path | None = None, trajectories: str | Path | None = None,
             fk: str | Path | None = None, xinren=None) -> "ReactionModels":
        """:meth:`ModelFiles.resolve` then :meth:`ModelFiles.load`."""
        return ModelFiles.resolve(out=out, aam=aam, model=model, trajectories=trajectories,
                                  fk=fk).load(xinren=xinren)
