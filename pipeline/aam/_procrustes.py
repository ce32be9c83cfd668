"""Generalised Procrustes analysis, the shape normalisation of Equ. 1 (implemented once, in
:mod:`emoreact.pipeline._similarity`, for every stage)."""

from .._similarity import (  # noqa: F401 - the AAM's public names for them
    align_similarity,
    apply_similarity,
    generalised_procrustes,
    invert_similarity,
    similarity_params,
)

__all__ = ["align_similarity", "apply_similarity", "generalised_procrustes", "invert_similarity",
           "similarity_params"]
