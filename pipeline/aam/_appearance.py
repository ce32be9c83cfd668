"""Dense feature images for feature-based AAMs: the texture the model learns and the regression
cascade reads is sampled from a feature image of the face instead of its raw grey levels.

Raw intensities make an AAM learn lighting, skin tone and camera response, and a model built on
a few faces transfers badly to new people. Feature-based AAMs (Tzimiropoulos & Pantic, ICCV 2013;
Antonakos et al., "Feature-based Lucas-Kanade and Active Appearance Models", IEEE TIP 2015;
menpofit's ``holistic_features``) warp a dense descriptor image instead — every pixel carries a
vector describing the local edge structure, which changes far less between people and cameras.

Three extractors, chosen by class (``[fit_aam] features`` names one through :data:`FEATURES`):

``grey``  the image itself (the classic AAM, seed 000 Equ. 2-3).
``igo``   image gradient orientations: ``(cos φ, sin φ)`` of the gradient of the lightly smoothed
          image, per pixel (Tzimiropoulos et al., "Subspace learning from image gradient
          orientations", PAMI 2012) — invariant to gain and bias, 2 channels.
``hog``   a dense HOG / dense-SIFT-like descriptor: gradient magnitude soft-binned into 8 signed
          orientations, pooled by a Gaussian of ``cell`` px, divided by the local energy of the
          pooled histogram over a Gaussian of ``2 cell`` px (block normalisation) — 8 channels.

Every extractor maps a float32 image ``(H, W)`` (grey) or ``(H, W, 3)`` (BGR) to a float32 feature
image ``(H, W, C)`` (``grey`` keeps the input's layout) with OpenCV's filters, so sampling it in
the reference frame is one ``cv2.remap`` whatever ``C``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import cv2
import numpy as np

from ..errors import ConfigError

__all__ = ["FEATURES", "FeatureImage", "GreyFeatures", "HOGFeatures", "IGOFeatures",
           "feature_extractor"]


@dataclass(frozen=True)
class FeatureImage:
    """Base of the dense feature extractors (see the module docstring)."""

    name: ClassVar[str] = ""
    #: whether the feature image is the input itself (no crop, no copy)
    identity: ClassVar[bool] = False

    def channels(self, image_channels: int) -> int:
        """Channels ``C`` of the feature image for an input with ``image_channels``."""
        raise NotImplementedError

    def __call__(self, image: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def preview(self, texture: np.ndarray) -> np.ndarray:
        """One displayable value per pixel of a feature texture ``(N, C)`` -> ``(N,)`` (the
        model figure draws it like a grey texture)."""
        return texture[:, 0]

    def mirror(self, features: np.ndarray) -> np.ndarray:
        """The feature image of the left-right mirrored input, from this one's: ``f(I[:, ::-1])
        = mirror(f(I))`` (to rounding). The mirrored fit pair (:func:`~._fit.fit_aam`) reads
        both of its images from one feature computation this way.

        Parameters
        ----------
        features : ndarray, shape (h, w[, C]) float32

        Returns
        -------
        ndarray, same shape, C-contiguous
        """
        return np.ascontiguousarray(features[:, ::-1])


def _grey(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


def _gradients(image: np.ndarray, smooth: float) -> tuple[np.ndarray, np.ndarray]:
    g = np.ascontiguousarray(_grey(image), dtype=np.float32)
    if smooth > 0:
        g = cv2.GaussianBlur(g, (0, 0), smooth)
    # central differences [-1, 0, 1] / 2 (ksize=1 is OpenCV's un-smoothed derivative)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    return gx, gy


def _magnitude(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """``sqrt(gx² + gy²)`` with numpy: cv2.magnitude's result changes in the last bit between
    calls in one process (seen with OpenCV 5.1), which would make model builds unreproducible."""
    m = gx * gx
    m += gy * gy
    return np.sqrt(m, out=m)


@dataclass(frozen=True)
class GreyFeatures(FeatureImage):
    """The image's own grey (or BGR) values."""

    name: ClassVar[str] = "grey"
    identity: ClassVar[bool] = True

    def channels(self, image_channels: int) -> int:
        return image_channels

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return image


@dataclass(frozen=True)
class IGOFeatures(FeatureImage):
    """Image gradient orientations ``(cos φ, sin φ)``; ``smooth`` is the pre-blur sigma, px.

    Where the gradient vanishes (flat regions) both channels go to zero smoothly rather than
    taking an arbitrary angle: ``cos φ = gx / (|g| + eps)``, ``eps`` in grey levels per px (a
    constant, so the features of a crop equal those of the whole image away from its border).
    """

    name: ClassVar[str] = "igo"
    smooth: float = 1.0
    eps: float = 1.0

    def channels(self, image_channels: int) -> int:
        return 2

    def __call__(self, image: np.ndarray) -> np.ndarray:
        gx, gy = _gradients(image, self.smooth)
        inv = 1.0 / (_magnitude(gx, gy) + np.float32(self.eps))
        return np.dstack([gx * inv, gy * inv])

    def mirror(self, features: np.ndarray) -> np.ndarray:
        """Mirrored, the x gradient changes sign: ``(cos φ, sin φ) -> (-cos φ, sin φ)``."""
        out = np.ascontiguousarray(features[:, ::-1])
        np.negative(out[..., 0], out=out[..., 0])
        return out


@dataclass(frozen=True)
class HOGFeatures(FeatureImage):
    """Dense histograms of oriented gradients (signed bins, Gaussian cells, block-normalised).

    Each gradient ``g`` votes into bin ``b`` (direction ``u_b`` at ``2πb / bins``) with
    ``max(0, g·u_b)² / |g|`` = ``|g| cos²`` of its angle to the bin, for angles under 90°: a
    smooth soft binning computed by one matrix product for all bins (no per-pixel scatter). The
    votes are pooled by a Gaussian of ``cell`` px (the cells) and divided by the square root of
    their energy summed over a square block of about ``8 cell`` px (block normalisation) plus
    ``eps`` (grey levels per px), so that flat regions stay near zero instead of amplifying noise.

    Attributes
    ----------
    bins : int
        Orientation bins over 0..2π (signed: a dark-to-light edge differs from light-to-dark).
    cell : float
        Sigma of the pooling Gaussian, px of the level image.
    eps : float
        Normalisation floor, in the units of the gradient (grey levels per px).
    """

    name: ClassVar[str] = "hog"
    bins: int = 8
    cell: float = 2.0
    eps: float = 2.0

    def channels(self, image_channels: int) -> int:
        return self.bins

    def preview(self, texture: np.ndarray) -> np.ndarray:
        """The local edge energy (norm over the bins)."""
        return np.linalg.norm(texture, axis=1)

    def mirror(self, features: np.ndarray) -> np.ndarray:
        """Mirrored, a gradient at angle θ points at π - θ: bin ``b`` takes the votes of bin
        ``(bins/2 - b) mod bins`` (every filter here is left-right symmetric)."""
        perm = (self.bins // 2 - np.arange(self.bins)) % self.bins
        return np.ascontiguousarray(features[:, ::-1][..., perm])

    def __call__(self, image: np.ndarray) -> np.ndarray:
        gx, gy = _gradients(image, 0.0)
        h, w = gx.shape
        # |g| cos² = (g / sqrt|g| · u_b)²: the two gradient channels are scaled once, rather than
        # the bins' votes (a per-pixel factor broadcast over 8 channels is numpy's slow case)
        r = _magnitude(gx, gy)
        r += np.float32(1e-3)
        np.sqrt(r, out=r)
        np.reciprocal(r, out=r)
        g = np.empty((h, w, 2), dtype=np.float32)
        np.multiply(gx, r, out=g[..., 0])
        np.multiply(gy, r, out=g[..., 1])
        votes = g.reshape(-1, 2) @ _bin_directions(self.bins)                  # (h*w, bins)
        np.maximum(votes, np.float32(0.0), out=votes)
        np.multiply(votes, votes, out=votes)
        k = 2 * int(np.ceil(2.0 * self.cell)) + 1                           # ±2σ kernel
        hist = cv2.GaussianBlur(votes.reshape(h, w, self.bins), (k, k), self.cell,
                                borderType=cv2.BORDER_REPLICATE).reshape(h, w, self.bins)
        flat = hist.reshape(-1, self.bins)
        np.multiply(flat, flat, out=votes)            # the votes' buffer is free again
        energy = cv2.reduce(votes, 1, cv2.REDUCE_SUM).reshape(h, w)
        # block normalisation over a (2k-1)² square around each pixel, as HOG's blocks; a
        # separable FIR filter rather than cv2.boxFilter, whose running sums are restarted per
        # thread stripe and so round differently with the machine's load (not reproducible)
        box = _box_kernel(2 * k - 1)
        energy = cv2.sepFilter2D(energy, -1, box, box, borderType=cv2.BORDER_REPLICATE)
        np.sqrt(energy, out=energy)
        energy += np.float32(self.eps)
        np.reciprocal(energy, out=energy)
        # in place and broadcast: the same products as cv2.multiply with an 8-channel merge of
        # the energy, without making that copy (HOG of a 140 px view ~0.95 -> 0.6 ms)
        np.multiply(hist, energy[..., None], out=hist)
        return hist


@lru_cache(maxsize=8)
def _box_kernel(size: int) -> np.ndarray:
    """``(size, 1)`` box filter taps (a constant table, made once per size)."""
    return np.full((size, 1), 1.0 / size, dtype=np.float32)


@lru_cache(maxsize=8)
def _bin_directions(bins: int) -> np.ndarray:
    """``(2, bins)`` unit vectors of the orientation bins (made once per bin count)."""
    theta = np.arange(bins) * (2.0 * np.pi / bins)
    return np.stack([np.cos(theta), np.sin(theta)]).astype(np.float32)


#: ``[fit_aam] features`` name -> extractor class
FEATURES: dict[str, type[FeatureImage]] = {c.name: c for c in (GreyFeatures, IGOFeatures, HOGFeatures)}


def feature_extractor(name: str) -> FeatureImage:
    """The extractor called ``name`` (``grey``, ``igo`` or ``hog``) with its default settings."""
    try:
        return FEATURES[str(name)]()
    except KeyError:
        raise ConfigError(f"[fit_aam] features: unknown {name!r} (known: {', '.join(FEATURES)})") from None
