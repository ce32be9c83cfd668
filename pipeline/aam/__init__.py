"""Active Appearance Models (seed 000 §2, Equ. 1-7): building, the model, fitting, tracking and
the geometric features of the fitted shape.

Model building (:func:`build_aam`), the model and its storage (:class:`AAM`, :func:`save_aam`,
:func:`load_aam`), fitting algorithms (:func:`fit_aam`: project-out and alternating inverse
compositional, cascaded linear regression) and fit results (:class:`FitResult`) live in separate
modules, after menpofit's separation of concerns.
"""

from ._appearance import FEATURES, feature_extractor
from ._build import BUILD_DEFAULTS, build_aam, init_errors, pca_rows, perturbed_inits
from ._detect import detect_faces, init_shape_from_box, match_box
from ._features import FEATURE_NAMES, face_frame, shape_features
from ._fit import ALGORITHMS, FitResult, fit_aam, texture_residual
from ._metrics import nme, normaliser
from ._model import AAM, SCHEMA, ScaleModel, load_aam, normalise_texture, save_aam
from ._procrustes import align_similarity, apply_similarity, generalised_procrustes
from ._track import AAMTracker
from ._warp import Frame, build_frame, sample_texture, warp_from_frame

__all__ = [
    "AAM", "AAMTracker", "ALGORITHMS", "BUILD_DEFAULTS", "FEATURES", "FEATURE_NAMES", "FitResult", "Frame",
    "SCHEMA", "ScaleModel", "align_similarity", "apply_similarity", "build_aam", "build_frame",
    "detect_faces", "face_frame", "feature_extractor", "fit_aam", "generalised_procrustes", "init_errors",
    "init_shape_from_box", "load_aam", "match_box", "nme", "normalise_texture", "normaliser",
    "pca_rows", "perturbed_inits", "sample_texture", "save_aam", "shape_features",
    "texture_residual", "warp_from_frame",
]
