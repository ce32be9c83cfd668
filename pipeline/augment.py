"""Augmentation of imported real landmarked faces: many training faces from few real ones.

:func:`augment_faces` appends ``[prepare] augment`` augmented rows per face of a
:class:`~emoreact.pipeline.dataset.FaceDataset` (the originals stay, unchanged, as the first rows).
Each augmented row is derived from one source face and keeps that face's ``subject`` and
``split``, so the splits stay subject-disjoint. Its image has the source's size and its landmarks
are exact for the transformed image. Operations, drawn per copy from the one
:class:`numpy.random.Generator` passed in (same generator state -> identical arrays):

1. **Mirror** (probability 1/2, ``augment_mirror``): horizontal flip, ``x' = W - 1 - x`` for pixel
   centres, points relabelled by the iBUG left/right permutation
   :data:`~emoreact.pipeline.faces.MIRROR` (68 points only). Yaw and roll change sign.
2. **Expression transfer** (probability ``augment_expression_fraction``): the face is warped,
   piecewise-affinely, from its own landmarks to its own shape moved to a level drawn from
   ``augment_levels`` by the synthetic expression model (:mod:`emoreact.pipeline.faces`): in the
   face's IOD-normalised face frame the displacement is ``apply_controls(s, level_controls(L)) -
   apply_controls(s, level_controls(3))`` (``s`` the face's own face-frame shape, the controls
   scaled by a per-subject :class:`~emoreact.pipeline.faces.Expressiveness`), mapped back to
   pixels. **The source face is assumed neutral (level 3)**: a face that already smiles gets the
   displacement on top of its smile, and its row is still labelled with the target level. The
   mesh (``scipy.spatial.Delaunay`` of the target points) holds the landmarks plus fixed anchors
   (image corners, edge midpoints, and a ring of 24 points at 1.3 x the face's extent about its
   centre), so only the face moves, the background stays put and the warp is continuous;
   resampling is one ``cv2.remap`` with the inverse map: for each output pixel, its triangle and
   barycentric coordinates in the TARGET mesh (the tables of the AAM's
   :func:`~emoreact.pipeline.aam._warp.barycentric_tables`, computed per triangle box) give its
   source position in the SOURCE mesh. Landmarks are mesh vertices, so they are exact. Mouth
   interiors are not synthesised: an opening mouth stretches the lips' texture.
3. **Similarity jitter** (when any of ``augment_jitter`` is non-zero): scale ``exp(N(0, sd0))``,
   rotation ``N(0, sd1)`` degrees (positive: clockwise on screen, added to the roll), shift
   ``N(0, sd2)`` x the face size (its larger landmark extent) about the landmarks' box centre,
   draws clipped at 2 sd; ``cv2.warpAffine`` with edge replication, landmarks moved by the same
   affine map (pixel centres at integer coordinates, as
   :func:`~emoreact.pipeline.importers.crop_to_landmarks`). A draw that would put a landmark
   outside the image is halved until it does not.
4. **Photometric** (``augment_photometric``): each of gamma, contrast/brightness, Gaussian blur,
   sensor noise and JPEG re-encoding (quality 30-90) with probability 1/2 (at least one).

Rows without expression transfer keep the source's level and label (NaN / -1 for ``pts``
imports); with it, ``level`` is the target level and ``label`` its class (sad < 2.5 <= neutral <=
3.5 < happy). ``names`` record provenance as ``"<source name>#aug<k>:<ops>"`` (ops joined by
``+``: ``mirror``, ``level<L>``, ``jitter``, ``gamma``, ``contrast``, ``blur``, ``noise``,
``jpeg<q>``), and ``attrs["augment"]`` the settings, counts and the neutral-source assumption.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import replace

import cv2
import numpy as np
from scipy.spatial import Delaunay

from .dataset import FaceDataset
from .errors import ConfigError, InputError
from .faces import (AugmentSettings, Expressiveness, PrepareSettings, level_controls,
                    level_label)
from .faces._expression import apply_controls
from .faces._shape import mirror_points
from .faces._shape import EYE_L, EYE_R

# AugmentSettings is defined with PrepareSettings (:mod:`.faces`), of which it is a view
__all__ = ["AugmentSettings", "augment_faces", "augmented_rows", "mirror_face", "jitter_face",
           "transfer_expression", "photometric"]

#: what joins a copy's source name and its operations in ``names`` (``face.png#aug2:mirror``)
AUG_MARK = "#aug"


def augmented_rows(names: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: which rows of a data set's ``names`` are augmented copies."""
    return np.char.find(np.asarray(names).astype(str), AUG_MARK) >= 0

#: The level every source face is assumed to show (neutral).
SOURCE_LEVEL = 3.0
#: The fixed ring around the face, as a multiple of its extent about its centre.
RING_FACTOR = 1.3
_RING_POINTS = 24
_JITTER_CLIP = 2.0  # draws clipped at this many sd

#: ``progress(iterable, total=..., desc=..., unit=...)``, e.g. ``RunContext.progress``
Progress = Callable[..., Iterable]


# ------------------------------------------------------------------------------------ geometry


def mirror_face(image: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flip a face left-right: ``x' = W - 1 - x`` and the iBUG 68-point relabelling.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
    points : ndarray, shape (68, 2)

    Returns
    -------
    image, points : the mirrored image and landmarks (point ``i`` is the mirror of the source's
        point ``MIRROR[i]``).
    """
    return np.ascontiguousarray(image[:, ::-1]), mirror_points(points, image.shape[1])


def _similarity(points: np.ndarray, scale: float, angle_deg: float,
                shift: np.ndarray) -> np.ndarray:
    """2x3 map: scale and rotate (clockwise on screen for angle > 0) about the landmarks' box
    centre, then shift by ``shift`` pixels."""
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    a = math.radians(angle_deg)
    r = scale * np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    t = centre + np.asarray(shift, dtype=float) - r @ centre
    return np.hstack([r, t[:, None]])


def jitter_face(image: np.ndarray, points: np.ndarray, *, scale: float, angle_deg: float,
                shift: tuple[float, float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Similarity-transform a face about its landmarks' box centre (edge replication).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
    points : ndarray, shape (P, 2)
        Pixel centres at integer coordinates (x, y).
    scale : float
    angle_deg : float
        Positive turns the face clockwise on screen (y points down).
    shift : (float, float)
        Pixels.

    Returns
    -------
    image, points : the same map applied to both (``points @ A.T + t``).
    """
    m = _similarity(np.asarray(points, float), scale, angle_deg, np.asarray(shift, float))
    h, w = image.shape[:2]
    out = cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out, np.asarray(points, float) @ m[:, :2].T + m[:, 2]


def _face_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The face frame of :mod:`emoreact.pipeline.faces._shape` (centroid 0, eyes horizontal, IOD
    1) and its map back: ``pixels = frame @ rot * iod + centroid``."""
    er, el = points[EYE_R].mean(axis=0), points[EYE_L].mean(axis=0)
    d = el - er
    iod = float(np.hypot(*d))
    if iod < 1e-6:
        raise InputError("the eye centres coincide; cannot find the face frame")
    c, s = d / iod
    rot = np.array([[c, s], [-s, c]])
    return (points - points.mean(axis=0)) @ rot.T / iod, rot, iod


def expression_target(points: np.ndarray, level: float,
                      ex: Expressiveness = Expressiveness()) -> np.ndarray:
    """The face's landmarks moved from neutral (level 3) to ``level`` by the expression model.

    Parameters
    ----------
    points : ndarray, shape (68, 2)
        Pixels; assumed to show a neutral face.
    level : float
        In [1, 5].
    ex : Expressiveness

    Returns
    -------
    ndarray, shape (68, 2)
        Pixels.
    """
    frame, rot, iod = _face_frame(np.asarray(points, float))
    at = {k: float(v[0]) for k, v in level_controls(np.array([level]), ex).items()}
    neutral = {k: float(v[0]) for k, v in level_controls(np.array([SOURCE_LEVEL]), ex).items()}
    d = apply_controls(frame, at, ex.asymmetry) - apply_controls(frame, neutral, ex.asymmetry)
    return np.asarray(points, float) + d @ rot * iod


def _anchors(points: np.ndarray, w: int, h: int) -> np.ndarray:
    """Fixed mesh points: image corners, edge midpoints and a ring at 1.3 x the face's extent."""
    xm, ym = (w - 1) / 2.0, (h - 1) / 2.0
    frame = np.array([[0, 0], [xm, 0], [w - 1, 0], [w - 1, ym], [w - 1, h - 1], [xm, h - 1],
                      [0, h - 1], [0, ym]], dtype=float)
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    ang = np.linspace(0.0, 2 * np.pi, _RING_POINTS, endpoint=False)
    u = np.stack([np.cos(ang), np.sin(ang)], 1)
    support = ((points - centre) @ u.T).max(axis=0)          # the convex hull's extent along u
    ring = centre + RING_FACTOR * support[:, None] * u
    ring = np.clip(ring, [0, 0], [w - 1, h - 1])
    anchors = np.concatenate([frame, ring])
    # a ring point clipped onto a frame point would duplicate it
    keep = np.ones(len(anchors), bool)
    for i in range(len(frame), len(anchors)):
        if np.min(np.abs(anchors[:i][keep[:i]] - anchors[i]).sum(axis=1)) < 0.5:
            keep[i] = False
    return anchors[keep]


def _locate(vertices: np.ndarray, triangles: np.ndarray, lo: np.ndarray,
            hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels of the box ``lo..hi`` inside ``triangles``: flat index into the box, triangle,
    barycentric coordinates (the first triangle wins on shared edges).

    The same tables as :func:`~emoreact.pipeline.aam._warp.barycentric_tables`, tested only for
    the pixels in each triangle's bounding box (O(pixels) instead of O(pixels x triangles)).
    Pure numpy: ``Delaunay.find_simplex`` computes its transforms with one LAPACK call per
    triangle, which a multi-threaded BLAS makes ~1000x slower on a busy machine.
    """
    v = vertices[triangles]                                            # (T, 3, 2)
    t_lo = np.maximum(np.floor(v.min(axis=1)).astype(np.int64), lo)
    t_hi = np.minimum(np.ceil(v.max(axis=1)).astype(np.int64), hi)
    size = np.maximum(t_hi - t_lo + 1, 0)                              # (T, 2): width, height
    count = size[:, 0] * size[:, 1]
    tri = np.repeat(np.arange(len(triangles)), count)
    local = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    px = t_lo[tri, 0] + local % size[tri, 0]
    py = t_lo[tri, 1] + local // size[tri, 0]
    a, d1, d2 = v[tri, 0], v[tri, 1] - v[tri, 0], v[tri, 2] - v[tri, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    det = np.where(np.abs(det) < 1e-12, 1e-12, det)
    rx, ry = px - a[:, 0], py - a[:, 1]
    l1 = (rx * d2[:, 1] - ry * d2[:, 0]) / det
    l2 = (d1[:, 0] * ry - d1[:, 1] * rx) / det
    l0 = 1.0 - l1 - l2
    eps = 1e-6
    inside = (l0 >= -eps) & (l1 >= -eps) & (l2 >= -eps)
    width = hi[0] - lo[0] + 1
    flat = (py - lo[1]) * width + (px - lo[0])
    flat, tri, bary = flat[inside], tri[inside], np.stack([l0, l1, l2], 1)[inside]
    flat, first = np.unique(flat, return_index=True)                  # first triangle wins
    return flat, tri[first], bary[first]


def warp_mesh(image: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Piecewise-affine warp of ``image`` taking mesh points ``src`` to ``dst`` (same count).

    The mesh is the Delaunay triangulation of the TARGET points ``dst``: each output pixel's
    triangle and barycentric coordinates in it give its source position, the same combination of
    the triangle's ``src`` vertices (the inverse map), and one ``cv2.remap`` (bilinear, edge
    replication) samples them. Only triangles with a moving vertex are resampled; every other
    pixel is copied unchanged. The map is continuous and takes every ``src`` vertex exactly to
    its ``dst``.
    """
    h, w = image.shape[:2]
    tri = Delaunay(dst).simplices
    moving = np.abs(dst - src).max(axis=1) > 1e-9
    tri = tri[moving[tri].any(axis=1)]
    out = image.copy()
    if not len(tri):
        return out
    corners = dst[tri].reshape(-1, 2)
    lo = np.clip(np.floor(corners.min(axis=0)).astype(np.int64), 0, [w - 1, h - 1])
    hi = np.clip(np.ceil(corners.max(axis=0)).astype(np.int64), 0, [w - 1, h - 1])
    flat, t, bary = _locate(dst, tri, lo, hi)
    pos = np.einsum("nk,nkd->nd", bary, src[tri[t]])
    bh, bw = hi[1] - lo[1] + 1, hi[0] - lo[0] + 1
    yy, xx = np.mgrid[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1]
    mx, my = xx.astype(np.float32).ravel(), yy.astype(np.float32).ravel()
    mx[flat], my[flat] = pos[:, 0], pos[:, 1]
    block = cv2.remap(image, mx.reshape(bh, bw), my.reshape(bh, bw), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE)
    mask = np.zeros(bh * bw, bool)
    mask[flat] = True
    mask = mask.reshape(bh, bw)
    region = out[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1]
    region[mask] = block[mask]
    return out


def transfer_expression(image: np.ndarray, points: np.ndarray, level: float,
                        ex: Expressiveness = Expressiveness()) -> tuple[np.ndarray, np.ndarray]:
    """Warp a (neutral, level 3) face to expression ``level``; see the module docstring.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
    points : ndarray, shape (68, 2)
    level : float
        Target level in [1, 5].
    ex : Expressiveness

    Returns
    -------
    image, points : the warped image and its landmarks (the target shape, exact: landmarks are
        mesh vertices).
    """
    points = np.asarray(points, float)
    if points.shape != (68, 2):
        raise InputError("expression transfer needs 68-point iBUG landmarks, got "
                         f"{points.shape[0]}")
    h, w = image.shape[:2]
    target = expression_target(points, level, ex)
    anchors = _anchors(points, w, h)
    src = np.concatenate([points, anchors])
    dst = np.concatenate([target, anchors])
    return warp_mesh(image, src, dst), target


# --------------------------------------------------------------------------------- photometric


def photometric(image: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, list[str]]:
    """Random gamma, contrast/brightness, blur, noise and JPEG (each with probability 1/2, at
    least one), in that order.

    Returns
    -------
    image : ndarray, uint8, same shape
    ops : list of str
        What was applied (``jpeg<q>`` with the quality).
    """
    names = ("gamma", "contrast", "blur", "noise", "jpeg")
    chosen = rng.random(len(names)) < 0.5
    if not chosen.any():
        chosen[int(rng.integers(len(names)))] = True
    img = image.astype(np.float32)
    ops = []
    if chosen[0]:
        g = float(np.exp(rng.normal(0.0, 0.25)))
        img = 255.0 * (np.clip(img, 0, 255) / 255.0) ** g
        ops.append("gamma")
    if chosen[1]:
        a, b = rng.uniform(0.7, 1.3), rng.uniform(-20.0, 20.0)
        img = a * (img - img.mean()) + img.mean() + b
        ops.append("contrast")
    if chosen[2]:
        img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.4, 1.4)))
        ops.append("blur")
    if chosen[3]:
        img = img + rng.normal(0.0, rng.uniform(1.0, 6.0), img.shape).astype(np.float32)
        ops.append("noise")
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if chosen[4]:
        q = int(rng.integers(30, 91))
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, q])
        if ok:
            dec = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
            if dec is not None and dec.shape == out.shape:
                out = dec
                ops.append(f"jpeg{q}")
    return out, ops


# ---------------------------------------------------------------------------------------- main


def _jitter_draw(points: np.ndarray, jitter: tuple[float, float, float],
                 rng: np.random.Generator) -> tuple[float, float, np.ndarray]:
    z = np.clip(rng.normal(size=4), -_JITTER_CLIP, _JITTER_CLIP)
    size = float((points.max(axis=0) - points.min(axis=0)).max())
    return float(z[0] * jitter[0]), float(z[1] * jitter[1]), z[2:] * jitter[2] * size


def _augment_one(image: np.ndarray, points: np.ndarray, settings: AugmentSettings,
                 ex: Expressiveness, rng: np.random.Generator, with_68: bool):
    """One augmented copy: (image, points, target level or None, ops, mirrored, roll change)."""
    h, w = image.shape[:2]
    do_mirror = settings.mirror and with_68 and bool(rng.random() < 0.5)
    do_expr = with_68 and settings.expression_fraction > 0 and \
        bool(rng.random() < settings.expression_fraction)
    level = float(settings.levels[int(rng.integers(len(settings.levels)))]) if do_expr else None
    do_photo = settings.photometric
    if not (do_mirror or do_expr or settings.any_jitter or do_photo):
        # every copy differs from its source: force one of the operations that are on
        if settings.mirror and with_68:
            do_mirror = True
        else:
            do_expr = True
            level = float(settings.levels[int(rng.integers(len(settings.levels)))])
    ops: list[str] = []
    roll = 0.0
    img, pts = image, np.asarray(points, float)
    if do_mirror:
        img, pts = mirror_face(img, pts)
        ops.append("mirror")
    if do_expr:
        img, pts = transfer_expression(img, pts, level, ex)
        ops.append(f"level{level:g}")
    if settings.any_jitter:
        log_s, angle, shift = _jitter_draw(pts, settings.jitter, rng)
        for _ in range(5):
            m = _similarity(pts, math.exp(log_s), angle, shift)
            moved = pts @ m[:, :2].T + m[:, 2]
            if (moved >= 0).all() and (moved[:, 0] <= w - 1).all() and (moved[:, 1] <= h - 1).all():
                break
            log_s, angle, shift = log_s / 2, angle / 2, shift / 2
        else:
            log_s, angle, shift = 0.0, 0.0, np.zeros(2)
        if log_s or angle or shift.any():
            img, pts = jitter_face(img, pts, scale=math.exp(log_s), angle_deg=angle, shift=shift)
            roll = angle
            ops.append("jitter")
    if do_photo:
        img, photo_ops = photometric(img, rng)
        ops += photo_ops
    return img, pts, level, ops, do_mirror, roll


def augment_faces(ds: FaceDataset, *, settings: PrepareSettings, rng: np.random.Generator,
                  progress: Progress | None = None) -> FaceDataset:
    """Append ``settings.augment`` augmented rows per face of ``ds`` (see the module docstring).

    Parameters
    ----------
    ds : FaceDataset
        Landmarked faces (``pts`` or ``imm`` imports); 68-point iBUG markup when the settings
        mirror or transfer expressions.
    settings : PrepareSettings
        ``augment`` (copies per face; 0 returns ``ds`` itself) and the ``augment_*`` keys
        (:attr:`~.faces.PrepareSettings.augmentation`).
    rng : numpy.random.Generator
        The one source of randomness (stream ``"prepare.augment"``; same state -> identical
        arrays).
    progress : callable, optional
        ``progress(iterable, total=..., desc=..., unit=...)`` over the source faces.

    Returns
    -------
    FaceDataset
        ``ds.n * (1 + augment)`` rows: the originals unchanged, then each face's copies in order
        (face 0's copies, face 1's, ...). Every copy keeps its source's subject and split.

    Raises
    ------
    ConfigError
        A 68-point operation on another markup, or every operation off.
    InputError
        Faces without landmarks.
    """
    copies = int(settings.augment)
    if copies == 0:
        return ds
    aug = settings.augmentation
    if ds.n == 0:
        raise InputError("nothing to augment: the data set is empty")
    if not ds.has_landmarks.all() or ds.n_points == 0:
        raise InputError(f"augmenting needs landmarked faces; {(~ds.has_landmarks).sum()} of "
                         f"{ds.n} images (source {ds.source!r}) have none")
    with_68 = ds.markup == "ibug68" and ds.n_points == 68
    if aug.needs_68_points and not with_68:
        raise ConfigError(f"prepare: augment_mirror and augment_expression_fraction need the "
                          f"68-point iBUG markup; the data set has {ds.n_points} points "
                          f"({ds.markup}): set augment_mirror = false and "
                          "augment_expression_fraction = 0 to augment it")
    if not (aug.any_jitter or aug.photometric or aug.needs_68_points):
        raise ConfigError("prepare: augment is on but every operation is off (augment_mirror, "
                          "augment_jitter, augment_photometric, augment_expression_fraction)")
    # one Expressiveness per subject, drawn in subject order: a person's copies share it
    people = np.unique(ds.subject)
    ex_of = {int(s): Expressiveness.sample(rng) for s in people}
    seeds = rng.integers(0, 2**63 - 1, size=ds.n)
    n_new = ds.n * copies
    images = np.empty((n_new,) + ds.images.shape[1:], np.uint8)
    marks = np.empty((n_new, ds.n_points, 2), np.float32)
    level = np.empty(n_new, np.float32)
    label = np.empty(n_new, np.int8)
    pose = np.empty((n_new, 3), np.float32)
    box = np.empty((n_new, 4), np.float32)
    names: list[str] = []
    source_row = np.repeat(np.arange(ds.n), copies)
    n_expr = n_mirror = 0
    it: Iterable[int] = range(ds.n)
    if progress is not None:
        it = progress(it, total=ds.n, desc="augment", unit="face")
    for i in it:
        frng = np.random.default_rng(int(seeds[i]))
        ex = ex_of[int(ds.subject[i])]
        for k in range(copies):
            j = i * copies + k
            img, pts, lv, ops, mirrored, roll = _augment_one(ds.images[i], ds.landmarks[i],
                                                             aug, ex, frng, with_68)
            images[j], marks[j] = img, pts
            if lv is None:
                level[j], label[j] = ds.level[i], ds.label[i]
            else:
                level[j], label[j] = lv, level_label(lv)
                n_expr += 1
            p = ds.pose[i].astype(float).copy()
            if mirrored:
                p[[0, 2]] *= -1
                n_mirror += 1
            p[2] += roll
            pose[j] = p
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            box[j] = (lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1])
            names.append(f"{ds.names[i]}{AUG_MARK}{k}:{'+'.join(ops)}")
    attrs = dict(ds.attrs)
    attrs["augment"] = {
        "copies": copies, "n_original": ds.n, "n_augmented": n_new, "n_mirrored": n_mirror,
        "n_expression": n_expr, **aug.to_attrs(),
        "source_level_assumed": SOURCE_LEVEL,
        "note": "originals are the first n_original rows; each copy keeps its source's subject "
                "and split; expression transfer assumes every source face is neutral (level 3) "
                "and labels the copy with its target level",
    }
    return replace(
        ds,
        images=np.concatenate([ds.images, images]),
        landmarks=np.concatenate([ds.landmarks, marks]),
        has_landmarks=np.concatenate([ds.has_landmarks, np.ones(n_new, bool)]),
        level=np.concatenate([ds.level, level]),
        label=np.concatenate([ds.label, label]),
        subject=np.concatenate([ds.subject, ds.subject[source_row]]),
        split=np.concatenate([ds.split, ds.split[source_row]]),
        pose=np.concatenate([ds.pose, pose]),
        glasses=np.concatenate([ds.glasses, ds.glasses[source_row]]),
        box=np.concatenate([ds.box, box]),
        names=np.concatenate([ds.names.astype(object), np.array(names, dtype=object)]).astype(str),
        attrs=attrs,
    )
