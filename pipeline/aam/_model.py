"""The Active Appearance Model: shape model (Equ. 1), texture model (Equ. 2-3), combined
appearance model (Equ. 4-7), and the per-scale reference frames and fitting tables.

Storage layout in ``aam.h5`` (registry kind ``aam``, :data:`~..registry.ARTEFACTS`): global arrays at the root
(``mean_shape``, ``shape_modes``, ``shape_var``, ``triangles``, ``box_template``) and one group
``scale{l}/`` per resolution level (coarse to fine) with its frame, texture model, combined model
and fitter tables. Root attributes hold the scalars (``diagonal``, ``channels``, ``plan``, ...).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..artefacts import check_values, read_artefact, write_artefact
from ..errors import ArtefactError, ConfigError
from ..registry import ARTEFACTS
from ._appearance import FeatureImage, feature_extractor
from ._detect import HaarDetector
from ._procrustes import align_similarity, apply_similarity
from ._warp import Frame, warp_from_frame

if TYPE_CHECKING:
    from ._workspace import FitWorkspace

__all__ = ["AAM", "ScaleModel", "load_aam", "normalise_texture", "save_aam"]


def normalise_texture(g_im: np.ndarray) -> np.ndarray:
    """Photometric normalisation ``g = (g_im - β) / α`` (Equ. 2).

    The seed fits α and β "recursively" against the normalised mean (Cootes); with the mean itself
    zero-mean and unit-variance that fixed point is the closed form used here: β the mean and α the
    standard deviation of the sampled texture. Works on a vector ``(D,)`` or rows ``(n, D)``.
    """
    g = np.asarray(g_im, dtype=np.float32)
    beta = g.mean(axis=-1, keepdims=True)
    g = g - beta
    alpha = np.sqrt((g * g).mean(axis=-1, keepdims=True))
    return g / np.maximum(alpha, 1e-6)


@dataclass
class ScaleModel:
    """One resolution level of the model.

    Attributes
    ----------
    factor : float
        Size of this level's frame relative to the finest (1.0).
    frame : Frame
        Reference frame; ``frame.shape`` is ``s0 = sigma * mean_shape + offset``.
    sigma : float
        Scale of the unit-norm mean shape in this frame.
    basis : ndarray, shape (2P, 4 + ks)
        Orthonormal frame-shape basis: 4 similarity directions then the shape modes (x, y
        interleaved), the parameters ``p`` the gradient-based fitters update.
    tex_mean : ndarray, shape (D,)
        Mean normalised texture ``g̃`` (D = N pixels × C channels, pixel-major).
    tex_modes : ndarray, shape (D, kg)
        ``P_g`` of Equ. 3 (orthonormal columns).
    tex_var : ndarray, shape (kg,)
    ws : float
        Shape weight ``W_s = ws·I`` of Equ. 4 (Cootes: sqrt of texture over shape total variance).
    q : ndarray, shape (ks + kg, kc)
        Eigenvectors ``Q`` of the combined model (Equ. 5); rows ``[:ks]`` are ``Q_s``.
    c_var : ndarray, shape (kc,)
    tables : dict of str to ndarray
        Fitter tables (precomputed Jacobians, regression matrices); see :mod:`._tables` and
        :mod:`._workspace`.
    """

    factor: float
    frame: Frame
    sigma: float
    basis: np.ndarray
    tex_mean: np.ndarray
    tex_modes: np.ndarray
    tex_var: np.ndarray
    ws: float = 1.0
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    c_var: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tables: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class AAM:
    """A multi-resolution Active Appearance Model.

    Attributes
    ----------
    mean_shape : ndarray, shape (P, 2)
        ``x̃`` of Equ. 1: Procrustes mean, centred, unit Frobenius norm.
    shape_modes : ndarray, shape (2P, ks)
        ``P_s`` (orthonormal columns, x/y interleaved).
    shape_var : ndarray, shape (ks,)
        Eigenvalues (variance of ``b_s``).
    triangles : ndarray, shape (T, 3)
        Delaunay triangulation of the mean shape.
    diagonal : float
        Bounding-box diagonal of the mean shape in the finest frame, pixels.
    channels : int
        1 (grey) or 3 (BGR): the images the model reads.
    scales : list of ScaleModel
        Coarse to fine.
    box_template : ndarray, shape (P, 2)
        Mean shape in face-box units (x, y in [0, 1] of the box) learned from Haar detections on
        the training set: ``init = box_xy + box_wh * template``.
    residual_threshold : float
        Texture residual above which a fit is flagged as failed.
    plan : list of dict
        Per scale (coarse to fine): ``{"algorithm": ..., "iterations": ...}`` — the default fit.
    meta : dict
        Build measurements and settings (markup, detector parameters, selection table, ...), as
        stored; read the settings through :attr:`shape_clip`, :attr:`tolerance` and
        :attr:`detector`.
    features : str
        The dense feature image the texture is sampled from (``grey``, ``igo``, ``hog``; see
        :mod:`._appearance`); textures have ``tex_channels`` values per frame pixel.
    image_diagonal : float
        See :attr:`view_diagonal`.
    """

    mean_shape: np.ndarray
    shape_modes: np.ndarray
    shape_var: np.ndarray
    triangles: np.ndarray
    diagonal: float
    channels: int
    scales: list[ScaleModel]
    box_template: np.ndarray
    residual_threshold: float = np.inf
    plan: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    features: str = "grey"
    image_diagonal: float = 0.0
    # the fitter's workspace (Pinocchio's model/data split): see :attr:`workspace`
    _workspace: FitWorkspace | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def workspace(self) -> FitWorkspace:
        """The fitter's :class:`~._workspace.FitWorkspace` for this model, built on first use.

        It is derived from the scales' tables as they are then; a model is complete when
        :func:`~._build.build_aam` returns it or :func:`load_aam` has read it, and is not changed
        afterwards. A copy of the model (``copy.copy``) builds its own.
        """
        ws = self._workspace
        if ws is None or ws.model is not self:
            from ._workspace import FitWorkspace

            ws = self._workspace = FitWorkspace(self)
        return ws

    @property
    def shape_clip(self) -> float:
        """Default ``|b_s|`` limit of a fit, standard deviations (``[fit_aam] shape_clip``)."""
        return float(self.meta["shape_clip"])

    @property
    def tolerance(self) -> float:
        """Default convergence test of a fit, frame px (``[fit_aam] tolerance``)."""
        return float(self.meta["tolerance"])

    @property
    def mirror_fit(self) -> bool:
        """Whether fits average with the mirrored image's fit by default (``[fit_aam]
        mirror_fit``; models built before it have it off)."""
        return bool(self.meta.get("mirror_fit", False))

    @property
    def retry_shifts(self) -> tuple[float, ...]:
        """Start shifts (fractions of the start shape's width) from which a fit flagged not
        converged is retried by default (``[fit_aam] retry_shifts``; models built before it and
        with it empty fit once).

        Raises
        ------
        ConfigError
            Stored shifts that :func:`retry_shift_values` refuses.
        """
        try:
            return retry_shift_values(self.meta.get("retry_shifts", ()))
        except ValueError as exc:
            raise ConfigError(f"[fit_aam] {exc}") from None

    @property
    def detector(self) -> HaarDetector:
        """The Haar detector the model was built with (its box template fits its boxes)."""
        return HaarDetector(**self.meta["detector"])

    @property
    def view_diagonal(self) -> float:
        """Shape diagonal (px) at which the finest level sees the face: ``image_diagonal`` when
        set, else the frame's ``diagonal``. The frame's warp weights are barycentric, so the
        frame's sampling density (``diagonal``) and the image resolution it samples are
        independent: a feature model can read a sharper image than its frame has pixels."""
        return float(self.image_diagonal or self.diagonal)

    @property
    def extractor(self) -> FeatureImage:
        """The feature extractor named by :attr:`features`."""
        return feature_extractor(self.features)

    @property
    def tex_channels(self) -> int:
        """Texture values per frame pixel: the feature image's channels."""
        return self.extractor.channels(self.channels)

    @property
    def n_points(self) -> int:
        return int(self.mean_shape.shape[0])

    @property
    def n_shape(self) -> int:
        return int(self.shape_modes.shape[1])

    @property
    def n_appearance(self) -> int:
        return int(self.scales[-1].q.shape[1])

    # -- shape model (Equ. 1) ----------------------------------------------------------------
    def shape_params(self, landmarks: np.ndarray, clip: float | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``b_s = P_s^T (x - x̃)`` of shapes aligned to the mean (Equ. 1 inverted).

        Parameters
        ----------
        landmarks : ndarray, shape (P, 2) or (n, P, 2)
        clip : float, optional
            Limit ``|b_s|`` to ``clip`` standard deviations.

        Returns
        -------
        b_s : ndarray, shape (ks,) or (n, ks)
        A, t : similarity from the model frame (unit mean) to the image
        """
        x = np.asarray(landmarks, dtype=np.float64)
        mean = np.broadcast_to(self.mean_shape, x.shape)
        A, t = align_similarity(x, mean)              # image -> model frame
        aligned = apply_similarity(A, t, x)
        b = (aligned - mean).reshape(*x.shape[:-2], -1) @ self.shape_modes
        if clip is not None:
            lim = clip * np.sqrt(self.shape_var)
            b = np.clip(b, -lim, lim)
        Ai = np.linalg.inv(A)
        return b, Ai, -np.einsum("...ij,...j->...i", Ai, t)

    def shape_instance(self, b_s: np.ndarray) -> np.ndarray:
        """``x = x̃ + P_s b_s`` (Equ. 1) in the unit-norm model frame, ``(P, 2)`` or ``(n, P, 2)``."""
        b = np.asarray(b_s, dtype=np.float64)
        d = b @ self.shape_modes.T
        return self.mean_shape + d.reshape(*b.shape[:-1], self.n_points, 2)

    # -- combined model (Equ. 4-7) -----------------------------------------------------------
    def appearance_params(self, b_s: np.ndarray, b_g: np.ndarray) -> np.ndarray:
        """``c = Q^T [W_s b_s; b_g]`` (Equ. 4-5, Q orthonormal), finest scale."""
        sm = self.scales[-1]
        b = np.concatenate([sm.ws * np.asarray(b_s), np.asarray(b_g)], axis=-1)
        return b @ sm.q

    def from_appearance(self, c: np.ndarray, scale: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """Shape and texture from appearance parameters ``c`` (Equ. 6-7).

        The seed's Equ. 6 prints ``x = x̃ + P_x W_x O_x c``; read as Cootes'
        ``x = x̃ + P_s W_s^{-1} Q_s c`` (``O``/``Q`` and ``W``/``W^{-1}`` garbled in extraction).

        Returns
        -------
        shape : ndarray, shape (P, 2), unit-norm model frame
        texture : ndarray, shape (D,), normalised texture ``g = g̃ + P_g Q_g c``
        """
        sm = self.scales[scale]
        ks = self.n_shape
        b = sm.q @ np.asarray(c, dtype=np.float64)
        shape = self.shape_instance(b[:ks] / sm.ws)
        tex = sm.tex_mean + sm.tex_modes @ b[ks:].astype(np.float32)
        return shape, tex

    def synthesise(self, c: np.ndarray, size: int | None = None, scale: int = -1
                   ) -> tuple[np.ndarray, np.ndarray]:
        """A face image from appearance parameters ``c`` (Equ. 6-7 then the inverse warp).

        Parameters
        ----------
        c : ndarray, shape (kc,)
        size : int, optional
            Side of the square output; default the frame size.

        Returns
        -------
        image : ndarray, shape (size, size) or (size, size, C) uint8
            Texture de-normalised to mean 128, std 40, on a black background.
        landmarks : ndarray, shape (P, 2)
        """
        shape, tex = self.from_appearance(c, scale)
        return self.render(shape, tex, size, scale)

    def render(self, shape: np.ndarray, texture: np.ndarray, size: int | None = None,
               scale: int = -1) -> tuple[np.ndarray, np.ndarray]:
        """Draw a model-frame ``shape`` (P, 2) with a normalised ``texture`` (D,) as an image,
        centred in a ``size`` square at the frame's scale (see :meth:`synthesise`)."""
        sm = self.scales[scale]
        size = size or int(1.25 * max(sm.frame.height, sm.frame.width))
        A, t = align_similarity(self.mean_shape, sm.frame.shape)
        pts = apply_similarity(A, t, np.asarray(shape, np.float64))
        pts = pts - pts.mean(0) + np.array([size / 2.0, size / 2.0])
        tex = np.asarray(texture, dtype=np.float64).reshape(sm.frame.n_pixels, self.tex_channels)
        if not self.extractor.identity:
            # a feature texture is no picture: the extractor's one-value preview, standardised
            # like a normalised grey texture
            tex = self.extractor.preview(tex)
            tex = ((tex - tex.mean()) / max(float(tex.std()), 1e-9))[:, None]
        tex_img = tex * 40.0 + 128.0
        img, _ = warp_from_frame(tex_img if tex_img.shape[1] > 1 else tex_img[:, 0], sm.frame, pts,
                                 (size, size))
        return np.clip(img, 0, 255).astype(np.uint8), pts


# ------------------------------------------------------------------------------------ storage


def _frame_arrays(prefix: str, f: Frame) -> dict[str, np.ndarray]:
    return {f"{prefix}/frame_shape": f.shape, f"{prefix}/frame_pixels": f.pixels,
            f"{prefix}/frame_weights": f.weights,
            f"{prefix}/frame_size": np.array([f.height, f.width], np.int64)}


def save_aam(path: str | Path, model: AAM, *, config: Any = None, seed: int | None = None,
             inputs: Any = ()) -> Path:
    """Write ``model`` to ``path`` as an ``aam`` artefact (atomic; registry kind ``aam``)."""
    arrays: dict[str, np.ndarray] = {
        "mean_shape": model.mean_shape, "shape_modes": model.shape_modes,
        "shape_var": model.shape_var, "triangles": model.triangles,
        "box_template": model.box_template,
    }
    for i, sm in enumerate(model.scales):
        p = f"scale{i}"
        arrays.update(_frame_arrays(p, sm.frame))
        arrays.update({f"{p}/basis": sm.basis, f"{p}/tex_mean": sm.tex_mean,
                       f"{p}/tex_modes": sm.tex_modes, f"{p}/tex_var": sm.tex_var,
                       f"{p}/q": sm.q, f"{p}/c_var": sm.c_var})
        for k, v in sm.tables.items():
            arrays[f"{p}/tables/{k}"] = v
    attrs = {
        "n_points": model.n_points, "diagonal": float(model.diagonal),
        "channels": int(model.channels), "n_scales": len(model.scales),
        "factors": [float(s.factor) for s in model.scales],
        "sigmas": [float(s.sigma) for s in model.scales],
        "ws": [float(s.ws) for s in model.scales],
        "residual_threshold": float(model.residual_threshold),
        "plan": model.plan, "meta": model.meta, "features": str(model.features),
        "image_diagonal": float(model.image_diagonal),
    }
    return write_artefact(path, ARTEFACTS["aam"], arrays, attrs=attrs,
                          units={"mean_shape": "unit-norm model frame",
                                 "box_template": "face-box units"},
                          config=config, seed=seed, inputs=inputs)


#: the shapes of an AAM's arrays in named dimensions (P points, S = 2P shape coordinates, T
#: triangles, ks shape modes; per scale N frame pixels, G texture samples = N x channels, K warp
#: Jacobian columns, M texture modes, kc combined modes); None: not checked
_GLOBAL_SHAPES = {"mean_shape": ("P", 2), "box_template": ("P", 2), "shape_modes": ("S", "ks"),
                  "shape_var": ("ks",), "triangles": ("T", 3)}
_SCALE_SHAPES = {"basis": ("S", "K"), "frame_pixels": ("N",), "frame_shape": ("P", 2),
                 "frame_size": (2,), "frame_weights": ("N", "P"), "tex_mean": ("G",),
                 "tex_modes": ("G", "M"), "tex_var": ("M",), "c_var": ("kc",), "q": (None, "kc"),
                 "tables/dwx": ("N", "K"), "tables/dwy": ("N", "K"), "tables/tri_inv": ("T", 2, 2),
                 "tables/vert_tri": ("P", "T"), "tables/grad_mean": ("G", 2),
                 "tables/grad_modes": ("G", 2, "M"), "tables/poic_r": ("K", "G"),
                 "tables/sdm_r": (None, "K", None)}


def _check_shapes(art: Any, n_scales: int) -> None:
    """Refuse an AAM whose arrays do not fit together (a damaged or hand-edited file would fail
    inside the fit's products instead): each named dimension of :data:`_SCALE_SHAPES` and
    :data:`_GLOBAL_SHAPES` takes one size throughout (per scale for the per-scale ones)."""
    def bind(dims: dict, name: str, want: tuple) -> None:
        if name not in art:
            return  # a missing array is the KeyError below, naming it
        got = art[name].shape
        ok = len(got) == len(want)
        for g, w in zip(got, want) if ok else ():
            if isinstance(w, str):
                ok = ok and dims.setdefault(w, g) == g
            elif w is not None:
                ok = ok and w == g
        if not ok:
            raise ArtefactError(f"{art.path}: dataset {name!r} of shape {got} does not fit the "
                                f"model's other arrays {dict(dims)}; the artefact is damaged: "
                                "remake it")

    shared: dict = {}
    for name, want in _GLOBAL_SHAPES.items():
        bind(shared, name, want)
    if shared.get("S", 0) != 2 * shared.get("P", 0) and "S" in shared:
        raise ArtefactError(f"{art.path}: shape_modes has {shared['S']} rows for "
                            f"{shared.get('P')} points; the artefact is damaged: remake it")
    for i in range(n_scales):
        dims = dict(shared)
        for name, want in _SCALE_SHAPES.items():
            bind(dims, f"scale{i}/{name}", want)


def retry_shift_values(values: Any) -> tuple[float, ...]:
    """``values`` as retry shifts: at most 16 fractions in (0, 0.5] of a start shape's width.

    Raises
    ------
    ValueError
        Not a list of such numbers (the message names ``retry_shifts``).
    """
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
        raise ValueError(f"retry_shifts must be a list of fractions in (0, 0.5], got {values!r}")
    if len(values) > 16:
        raise ValueError(f"retry_shifts must be a list of at most 16 shifts, got {len(values)}")
    for j, v in enumerate(values):
        if (isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v)
                or not 0 < v <= 0.5):
            raise ValueError(f"retry_shifts[{j}] must be a fraction in (0, 0.5] of the face's "
                             f"width, got {v!r}")
    return tuple(float(v) for v in values)


def load_aam(path: str | Path) -> AAM:
    """Read an ``aam`` artefact written by :func:`save_aam`.

    Raises
    ------
    ArtefactError
        Missing file, wrong schema/version, or missing arrays (the message names the file).
    """
    # no AAM array holds magnitudes near 1e9 (pixels, variances, gradients: < 1e4): a larger
    # finite value is damage, and would overflow in the fit instead of being refused here
    art = check_values(read_artefact(path, ARTEFACTS["aam"]), text=(), bound=(("*",), 1e9))
    a = art.attrs
    try:
        _check_shapes(art, int(a["n_scales"]))
        tri = art["triangles"].astype(np.int32)
        scales = []
        for i in range(int(a["n_scales"])):
            p = f"scale{i}"
            h, w = (int(v) for v in art[f"{p}/frame_size"])
            frame = Frame(shape=art[f"{p}/frame_shape"], height=h, width=w, triangles=tri,
                          pixels=art[f"{p}/frame_pixels"], weights=art[f"{p}/frame_weights"])
            tables = {k.split("/", 2)[2]: v for k, v in art.arrays.items()
                      if k.startswith(f"{p}/tables/")}
            scales.append(ScaleModel(
                factor=float(a["factors"][i]), frame=frame, sigma=float(a["sigmas"][i]),
                basis=art[f"{p}/basis"], tex_mean=art[f"{p}/tex_mean"],
                tex_modes=art[f"{p}/tex_modes"], tex_var=art[f"{p}/tex_var"],
                ws=float(a["ws"][i]), q=art[f"{p}/q"], c_var=art[f"{p}/c_var"], tables=tables))
        model = AAM(mean_shape=art["mean_shape"], shape_modes=art["shape_modes"],
                    shape_var=art["shape_var"], triangles=tri, diagonal=float(a["diagonal"]),
                    channels=int(a["channels"]), scales=scales, box_template=art["box_template"],
                    residual_threshold=float(a["residual_threshold"]), plan=list(a["plan"]),
                    meta=dict(a["meta"] or {}),
                    # files from before feature AAMs have neither attribute: grey, frame-sized
                    features=str(a["features"]) if "features" in a else "grey",
                    image_diagonal=float(a["image_diagonal"]) if "image_diagonal" in a else 0.0)
        model.extractor                                   # an unknown feature name fails here,
        model.retry_shifts                                # so do bad retry shifts
        model.detector                                    # and an unknown fallback cascade
    except KeyError as exc:
        raise ArtefactError(f"{art.path}: incomplete AAM artefact (missing {exc})") from None
    except ConfigError as exc:
        raise ArtefactError(f"{art.path}: {exc}") from None
    except (TypeError, ValueError, IndexError) as exc:  # attributes of another type or length
        raise ArtefactError(f"{art.path}: damaged AAM attributes ({exc})") from None
    return model
