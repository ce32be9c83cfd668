"""XIN-REN face robot (seed 001, Ren & Huang): simulator, energy-based forward kinematics and the
smooth inverse kinematics of Algorithms 1-2, with the paper's evaluation (Tables II-V).

Public API (CONTRACTS.md):

- :func:`retarget_68_to_48` — performer 68-point landmarks -> robot target shapes (T, 48, 2).
- :func:`load_fk` — the fitted FK model from ``xinren_fk.h5``.
- :func:`imitate` — Algorithm 2: target shapes -> servo commands (T, 7).
- :func:`similarity_metrics` — G^S, G^T, G^D.
"""

from __future__ import annotations

from pathlib import Path

from ..artefacts import read_artefact
from ._align import align_to
from ._evaluate import (METHODS, collect_samples, evaluate_fk, evaluate_imitation, fit_jaeckel,
                        run_method)
from ._fk import FK_KINDS, FKModel, energy_features, fit_fk
from ._ik import IK_SOLVERS, ik_config, imitate, predictor_weights, solve_ik, solve_ik_batch
from ._layout import (CORRESPONDENCE_68, FACE_H, FACE_W, N_POINTS, NOSE_TIP, REGIONS,
                      neutral_shape, retarget_68_to_48)
from ._metrics import fk_deviations, rmse_c, similarity_metrics
from ._report import fk_report, imitation_report
from ._sequences import CATEGORIES, animator_sequences, performer_sequences
from ._simulator import N_SERVOS, SERVO_NAMES, FaceRobotSimulator, SimulatorParams

__all__ = [
    "SAMPLES_SCHEMA", "FK_SCHEMA", "IMITATION_SCHEMA",
    "retarget_68_to_48", "load_fk", "imitate", "similarity_metrics",
    "FaceRobotSimulator", "SimulatorParams", "N_SERVOS", "SERVO_NAMES",
    "FKModel", "FK_KINDS", "fit_fk", "energy_features", "fit_jaeckel",
    "IK_SOLVERS", "ik_config", "predictor_weights", "solve_ik", "solve_ik_batch",
    "align_to", "neutral_shape", "CORRESPONDENCE_68", "REGIONS", "NOSE_TIP", "N_POINTS",
    "FACE_W", "FACE_H", "fk_deviations", "rmse_c", "collect_samples", "evaluate_fk",
    "evaluate_imitation", "run_method", "METHODS", "CATEGORIES", "animator_sequences",
    "performer_sequences", "fk_report", "imitation_report",
]

SAMPLES_SCHEMA = "emoreact.xinren_samples"
FK_SCHEMA = "emoreact.xinren_fk"
IMITATION_SCHEMA = "emoreact.xinren_imitation"


def load_fk(path: str | Path, kind: str = "energy") -> FKModel:
    """Load a fitted FK model (default the energy model of Eq. 7-8) from ``xinren_fk.h5``.

    Parameters
    ----------
    path : path-like
        An ``emoreact.xinren_fk`` artefact.
    kind : {"energy", "linear", "bp", "cubic"}

    Raises
    ------
    ArtefactError
        Missing file, wrong schema, or no such model in it.
    """
    art = read_artefact(path, FK_SCHEMA)
    return FKModel.from_arrays(art.arrays, kind, where=str(path))
