"""Active Appearance Models (seed 000 §2, Equ. 1-7): building, the model, fitting, tracking and
the geometric features of the fitted shape.

The stage (``emoreact fit-aam``) is :func:`build_and_fit`, from a data set and
:class:`FitAAMSettings` (``[fit_aam]``) to an :class:`AAMFit` that writes ``aam.h5`` and
``features.h5``. Model building (:func:`build_aam`), the model and its storage (:class:`AAM`,
:func:`save_aam`, :func:`load_aam`), the fitter's per-model workspace (:class:`FitWorkspace`),
the fitting algorithms chosen by class (:data:`ALGORITHMS`: project-out and alternating inverse
compositional sharing one loop, the cascaded linear regression) and fitting (:func:`fit_aam`,
:class:`FitResult`) live in separate modules, after menpofit's separation of concerns.
"""

from ._algorithms import (ALGORITHMS, AlternatingIC, CascadeThenProjectOut, FitAlgorithm,
                          InverseCompositional, ProjectOutIC, RegressionCascade)
from ._appearance import FEATURES, feature_extractor
from ._build import build_aam, init_errors, pca_rows, perturbed_inits
from ._detect import FALLBACK_CASCADES, HaarDetector, detect_faces, init_shape_from_box, match_box
from ._features import FEATURE_NAMES, face_frame, shape_features
from ._fit import FitResult, estimated_ms, fit_aam, plan_steps, retry_starts, texture_residual
from ._metrics import nme, normaliser
from ._model import AAM, ScaleModel, load_aam, normalise_texture, save_aam
from ._procrustes import align_similarity, apply_similarity, generalised_procrustes
from ._settings import FitAAMSettings
from ._stage import MODEL_PNG, OVERLAY_PNG, AAMFit, FitAAMPaths, build_and_fit, fit_plan
from ._track import AAMTracker
from ._warp import Frame, build_frame, outer_band, sample_texture, warp_from_frame
from ._workspace import FitWorkspace, LevelWorkspace

__all__ = [
    "AAM", "AAMFit", "AAMTracker", "ALGORITHMS", "AlternatingIC", "CascadeThenProjectOut",
    "FALLBACK_CASCADES", "FEATURES", "FEATURE_NAMES", "MODEL_PNG", "OVERLAY_PNG", "FitAAMPaths", "FitAAMSettings", "FitAlgorithm", "FitResult",
    "FitWorkspace", "Frame", "HaarDetector", "InverseCompositional", "LevelWorkspace",
    "ProjectOutIC", "RegressionCascade", "ScaleModel", "align_similarity", "apply_similarity",
    "build_aam", "build_and_fit", "build_frame", "outer_band", "detect_faces", "estimated_ms", "face_frame",
    "feature_extractor", "fit_aam", "fit_plan", "generalised_procrustes", "init_errors",
    "init_shape_from_box", "load_aam", "match_box", "nme", "normalise_texture", "normaliser",
    "pca_rows", "perturbed_inits", "plan_steps", "retry_starts", "sample_texture", "save_aam",
    "shape_features",
    "texture_residual", "warp_from_frame",
]
