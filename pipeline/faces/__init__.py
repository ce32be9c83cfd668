"""Embedded synthetic faces: a fast renderer of 68-point iBUG/300-W faces with exact landmarks.

Public API (CONTRACTS.md, "Synthetic faces"):

- :func:`render_dataset` — the ``emoreact prepare`` data set (a :class:`~..dataset.FaceDataset`).
- :func:`render_video` — an mp4 of one person following a level schedule, plus its truth ``.h5``.
- :func:`expression_landmarks`, :func:`level_landmarks` — landmark sequences without rendering.
- :func:`contact_sheet` — a PNG grid of sample faces with landmarks, levels and classes.
- :func:`load_shape_model` — the identity shape modes shipped in ``datasets/face_shape_modes.npz``
  (PCA of Procrustes-aligned real landmarks), and :func:`shape_statistics` to compare shape sets.
"""

from ._expression import OTHER_EXPRESSIONS, Expressiveness, level_controls
from ._generate import (DEFAULTS, expression_landmarks, face_box, level_label, level_landmarks,
                        render_dataset, render_one, sample_scene)
from ._render import Identity, Scene, draw_background, make_identity, render_face
from ._shape import MIRROR, ShapeModel, load_shape_model, procrustes_align, shape_modes_path
from ._sheet import contact_sheet
from ._stats import shape_statistics
from ._video import TRUTH_SCHEMA, VIDEO_DEFAULTS, parse_schedule, render_video

__all__ = [
    "DEFAULTS", "VIDEO_DEFAULTS", "TRUTH_SCHEMA", "OTHER_EXPRESSIONS", "Expressiveness",
    "Identity", "Scene", "ShapeModel", "MIRROR",
    "render_dataset", "render_video", "render_face", "render_one", "expression_landmarks",
    "level_landmarks", "level_controls", "contact_sheet", "make_identity", "sample_scene",
    "draw_background", "face_box", "level_label", "load_shape_model", "procrustes_align",
    "shape_statistics", "parse_schedule", "shape_modes_path",
]
