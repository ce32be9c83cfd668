"""The face renderer: identity + expressed shape + scene -> image and exact 68 landmarks.

Everything is drawn with OpenCV primitives on a uint8 canvas at sub-pixel precision (``shift=4``,
anti-aliased), then lit by a shading field built from separable Gaussians (no per-pixel Python).
The stored landmarks are the very points the polygons are drawn through: the face polygon's lower
boundary is the jaw line (0-16), the eye-white polygons are the eyelid contours (36-41, 42-47), the
outer lip polygon is 48-59 and the mouth opening 60-67; the brows are bands centred on 17-26 and
the nose base line runs through 31-35.

Faces are made to look face-like to a Viola-Jones cascade: eye sockets and brows darker than the
cheeks, a lit nose bridge between darker eyes, a darker mouth, and a face/background boundary.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ._expression import Expressiveness, sanitize
from ._settings import PrepareSettings
from ._shape import (EYE_L, EYE_R, LIP_INNER, LIP_OUTER, ShapeModel, load_shape_model,
                     rotation_matrix)

__all__ = ["Identity", "Scene", "make_identity", "neutral_shape", "project", "render_face",
           "draw_background"]

_SHIFT = 4
_ONE = 1 << _SHIFT
_AA = cv2.LINE_AA

# Identity-mode standard deviations relative to the real eigenvalues. Mode 0 of the real set is
# head yaw (antisymmetric, nose sideways) and mode 2 mostly mouth opening: explicit pose and
# expression supply those, so they are damped here (see datasets/README.md for the comparison).
_MODE_SCALE = np.array([0.15, 0.8, 0.4, 0.85, 1.2, 0.75, 1.15, 0.6, 0.9, 0.9, 0.9, 0.8])

# skin tones (BGR) from light to dark; an identity interpolates between neighbours
_SKIN = np.array([[196, 212, 240], [160, 185, 225], [130, 160, 205], [95, 125, 175],
                  [75, 100, 145], [60, 80, 118]], dtype=float)
_HAIR = np.array([[25, 25, 30], [30, 45, 70], [45, 75, 115], [80, 130, 175], [150, 150, 155],
                  [20, 30, 45]], dtype=float)
TEETH = (205, 210, 210)  # BGR
_IRIS = np.array([[30, 50, 80], [20, 35, 55], [120, 90, 60], [70, 100, 80], [40, 60, 90]],
                 dtype=float)


@dataclass
class Identity:
    """One synthetic person (everything fixed across that person's images).

    ``neutral`` is the person's neutral 68-point shape in the face frame (IOD 1); the other fields
    are appearance: colours are BGR floats 0..255, lengths IOD units.
    """

    seed: int
    b: np.ndarray
    neutral: np.ndarray
    skin: np.ndarray
    lip: np.ndarray
    hair: np.ndarray
    brow: np.ndarray
    iris: np.ndarray
    clothing: np.ndarray
    hair_style: int          # 0 short, 1 medium, 2 long, 3 bald
    hairline: float          # forehead height above the brows
    head_top: float          # head top above the jaw ends
    head_width: float
    brow_thickness: float
    glasses: int             # 0 none, 1 glasses (worn in every image)
    glasses_size: float
    expressiveness: Expressiveness = field(default_factory=Expressiveness)


@dataclass
class Scene:
    """Per-image conditions. Angles in degrees, positions and lengths in pixels."""

    pose: np.ndarray                 # yaw, pitch, roll
    centre: np.ndarray               # image position of the face frame's origin
    iod: float                       # inter-ocular distance in px
    light: np.ndarray                # unit (x, y, z) direction towards the light
    light_strength: float            # diffuse share, 0..1
    ambient: float                   # overall brightness factor
    blur: float                      # Gaussian sigma, px
    noise: float                     # Gaussian sigma, grey levels
    sunglasses: bool = False
    gaze: np.ndarray = field(default_factory=lambda: np.zeros(2))  # iris offset, IOD


def _pick(palette: np.ndarray, t: float) -> np.ndarray:
    i = min(int(t * (len(palette) - 1)), len(palette) - 2)
    f = t * (len(palette) - 1) - i
    return (1 - f) * palette[i] + f * palette[i + 1]


def neutral_shape(b: np.ndarray, model: ShapeModel, eye_spacing: float = 1.0,
                  nose_scale: float = 1.0, mouth_scale: float = 1.0) -> np.ndarray:
    """A person's neutral face-frame shape: mean + identity modes, explicit eye spacing, nose and
    mouth size, then the mouth closed (the real mean has lips slightly apart).

    Parameters
    ----------
    b : ndarray, shape (k,)
        Identity mode coefficients (IOD units).

    Returns
    -------
    ndarray, shape (68, 2)
    """
    s = model.shape(b)
    for eye, brow in ((EYE_R, np.arange(17, 22)), (EYE_L, np.arange(22, 27))):
        dx = (eye_spacing - 1.0) * s[eye, 0].mean()
        s[eye, 0] += dx
        s[brow, 0] += 0.6 * dx
    nose = np.arange(27, 36)
    nc = s[30]
    s[nose] = nc + (s[nose] - nc) * nose_scale
    mouth = np.arange(48, 68)
    mc = s[mouth].mean(axis=0)
    s[mouth] = mc + (s[mouth] - mc) * mouth_scale
    # close the mouth: inner upper and lower lips meet on their midline
    for up, lo in ((61, 67), (62, 66), (63, 65)):
        m = 0.5 * (s[up, 1] + s[lo, 1])
        s[up, 1] = s[lo, 1] = m
    s[[60, 64], 1] = 0.5 * (s[[60, 64], 1] + s[[48, 54], 1])
    return sanitize(s)


def make_identity(seed: int, model: ShapeModel | None = None,
                  glasses_fraction: float = PrepareSettings.glasses_fraction) -> Identity:
    """The person with this seed (same seed -> same person, whatever else is rendered); wears
    glasses with probability ``glasses_fraction`` (default ``[prepare] glasses_fraction``'s)."""
    model = model or load_shape_model()
    rng = np.random.default_rng([int(seed), 0x1D])
    k = model.n_modes
    sd = np.sqrt(model.variances) * _MODE_SCALE[:k]
    b = np.clip(rng.standard_normal(k), -2.5, 2.5) * sd
    neutral = neutral_shape(b, model, eye_spacing=rng.uniform(0.94, 1.06),
                            nose_scale=rng.uniform(0.88, 1.12), mouth_scale=rng.uniform(0.9, 1.1))
    skin = _pick(_SKIN, rng.uniform()) * rng.uniform(0.95, 1.05, 3)
    hair = _pick(_HAIR, rng.uniform()) * rng.uniform(0.9, 1.1, 3)
    lum = np.array([0.114, 0.587, 0.299])  # BGR luminance weights
    if abs(hair @ lum - skin @ lum) < 0.3 * (skin @ lum):
        # hair as bright as the skin hides the head's outline in grey: darken it so the face
        # stays a face to a grey-level detector
        hair = hair * (0.55 * (skin @ lum) / max(hair @ lum, 1.0))
    lip_tint = np.array([0.78, 0.74, 0.92]) * rng.uniform(0.85, 1.0)
    brow = np.minimum(hair, 0.5 * skin) * rng.uniform(0.75, 1.0)
    return Identity(
        seed=int(seed), b=b, neutral=neutral,
        skin=np.clip(skin, 0, 255), lip=np.clip(skin * lip_tint, 0, 255), hair=hair, brow=brow,
        iris=_pick(_IRIS, rng.uniform()), clothing=rng.uniform(20, 230, 3),
        hair_style=int(rng.choice(4, p=[0.4, 0.3, 0.2, 0.1])),
        hairline=rng.uniform(0.55, 0.85), head_top=rng.uniform(1.05, 1.3),
        head_width=rng.uniform(0.97, 1.06), brow_thickness=rng.uniform(0.08, 0.13),
        glasses=int(rng.uniform() < glasses_fraction), glasses_size=rng.uniform(0.9, 1.1),
        expressiveness=Expressiveness.sample(rng),
    )


def _aux_points(s: np.ndarray, ident: Identity) -> dict[str, np.ndarray]:
    """Non-landmark geometry in the face frame, as (n, 3) points with depth."""
    y0 = 0.5 * (s[0, 1] + s[16, 1])
    a = 0.5 * (s[16, 0] - s[0, 0]) * ident.head_width
    xc = 0.5 * (s[16, 0] + s[0, 0])
    th = np.linspace(0.0, np.pi, 13)
    arc = np.stack([xc + a * np.cos(th), y0 - ident.head_top * np.sin(th),
                    -0.15 - 0.2 * np.cos(th) ** 2], axis=1)
    arc[0, :2], arc[-1, :2] = s[16], s[0]
    brow_y = s[17:27, 1].min()
    hl = np.stack([xc + 0.97 * a * np.cos(th), np.minimum(y0 - 0.05, brow_y - ident.hairline *
                   np.sin(th) ** 0.6 - 0.12), 0.1 - 0.4 * np.cos(th) ** 2], axis=1)
    out_a, out_b = a + 0.12, ident.head_top + 0.2
    hair_bottom = {0: y0 + 0.05, 1: y0 + 0.4, 2: y0 + 2.2, 3: y0}[ident.hair_style]
    th2 = np.linspace(0.0, np.pi, 15)
    outer = np.stack([xc + out_a * np.cos(th2), y0 - out_b * np.sin(th2),
                      -0.3 - 0.2 * np.cos(th2) ** 2], axis=1)
    sides = np.array([[xc - out_a, hair_bottom, -0.5], [xc - a + 0.05, hair_bottom, -0.4],
                      [xc + a - 0.05, hair_bottom, -0.4], [xc + out_a, hair_bottom, -0.5]])
    chin_y = s[8, 1]
    neck = np.array([[xc - 0.55 * a, y0 + 0.9, -0.5], [xc + 0.55 * a, y0 + 0.9, -0.5],
                     [xc + 0.62 * a, chin_y + 0.75, -0.5], [xc + 2.2 * a, chin_y + 1.2, -0.6],
                     [xc + 2.4 * a, chin_y + 5.0, -0.6], [xc - 2.4 * a, chin_y + 5.0, -0.6],
                     [xc - 2.2 * a, chin_y + 1.2, -0.6], [xc - 0.62 * a, chin_y + 0.75, -0.5]])
    ears = np.array([[xc - a - 0.02, y0 + 0.15, -0.6], [xc + a + 0.02, y0 + 0.15, -0.6]])
    return {"arc": arc, "hairline": hl, "hair_outer": outer, "hair_sides": sides, "neck": neck,
            "ears": ears}


def project(points: np.ndarray, depth: np.ndarray | None, scene: Scene) -> np.ndarray:
    """Rotate face-frame points (n, 2) with per-point depth (n,) — or (n, 3) — by the scene's pose
    and map them to pixels (weak perspective): returns (n, 2)."""
    p = np.asarray(points, dtype=float)
    if p.shape[1] == 2:
        p = np.column_stack([p, depth])
    r = rotation_matrix(*scene.pose)
    return scene.centre + scene.iod * (p @ r.T)[:, :2]


def _pts(p: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(p) * _ONE).astype(np.int32).reshape(-1, 1, 2)


def _col(c: np.ndarray) -> tuple[float, float, float]:
    return tuple(min(255.0, max(0.0, float(v))) for v in c)


def _fill(img: np.ndarray, poly: np.ndarray, colour) -> None:
    cv2.fillPoly(img, [_pts(poly)], colour, _AA, _SHIFT)


def _composite(canvas: np.ndarray, poly: np.ndarray, draw) -> None:
    """Draw ``draw(layer, offset)`` clipped to polygon ``poly`` (anti-aliased edge)."""
    h, w = canvas.shape[:2]
    x0 = max(int(np.floor(poly[:, 0].min())) - 1, 0)
    y0 = max(int(np.floor(poly[:, 1].min())) - 1, 0)
    x1 = min(int(np.ceil(poly[:, 0].max())) + 2, w)
    y1 = min(int(np.ceil(poly[:, 1].max())) + 2, h)
    if x1 <= x0 or y1 <= y0:
        return
    roi = canvas[y0:y1, x0:x1]
    layer = roi.copy()
    off = np.array([x0, y0], dtype=float)
    draw(layer, off)
    mask = np.zeros(roi.shape[:2], np.uint8)
    _fill(mask, poly - off, 255)
    a = (mask.astype(np.float32) * (1.0 / 255.0))[..., None]
    roi[...] = (roi * (1.0 - a) + layer * a + 0.5).astype(np.uint8)


def draw_background(h: int, w: int, rng: np.random.Generator, clutter: int = 8,
                    color: bool = True) -> np.ndarray:
    """A cluttered background: a base colour and random rectangles, discs and bars, softened.

    Returns
    -------
    ndarray, shape (h, w, 3), uint8
    """
    base = rng.uniform(30, 225) * rng.uniform(0.8, 1.2, 3) if color else np.full(3, rng.uniform(30, 225))
    img = np.empty((h, w, 3), np.uint8)
    img[:] = np.clip(base, 0, 255).astype(np.uint8)
    for _ in range(int(rng.integers(0, clutter + 1))):
        c = _col(rng.uniform(0, 255, 3) if color else np.full(3, rng.uniform(0, 255)))
        kind = rng.integers(3)
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        size = rng.uniform(0.05, 0.45) * max(h, w)
        if kind == 0:
            x2, y2 = x + size * rng.uniform(0.3, 1.5), y + size * rng.uniform(0.3, 1.5)
            cv2.rectangle(img, (int(x), int(y)), (int(x2), int(y2)), c, -1)
        elif kind == 1:
            cv2.circle(img, (int(x), int(y)), int(size / 2), c, -1, _AA)
        else:
            ang = rng.uniform(0, np.pi)
            d = np.array([np.cos(ang), np.sin(ang)]) * size
            cv2.line(img, (int(x - d[0]), int(y - d[1])), (int(x + d[0]), int(y + d[1])), c,
                     int(rng.integers(1, 6)), _AA)
    return cv2.GaussianBlur(img, (0, 0), 1.5)


def _gauss(xs: np.ndarray, ys: np.ndarray, c: np.ndarray, sx: float, sy: float,
           amp: float = 1.0) -> np.ndarray:
    """A separable 2-D Gaussian bump of height ``amp`` on the grid ``ys x xs`` (float32)."""
    gx = np.exp(np.float32(-0.5 / sx ** 2) * (xs - np.float32(c[0])) ** 2)
    gy = np.exp(np.float32(-0.5 / sy ** 2) * (ys - np.float32(c[1])) ** 2) * np.float32(amp)
    return gy[:, None] * gx[None, :]


def render_face(ident: Identity, shape: np.ndarray, scene: Scene, size: tuple[int, int],
                background: np.ndarray, rng: np.random.Generator, color: bool = False,
                model: ShapeModel | None = None, clean: bool = False,
                happy: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Render one face.

    Parameters
    ----------
    ident : Identity
    shape : ndarray, shape (68, 2)
        The expressed face-frame shape (``apply_controls`` of the identity's neutral shape).
    scene : Scene
    size : (int, int)
        Image (height, width).
    background : ndarray, shape (H, W, 3), uint8
    rng : numpy.random.Generator
        Used for the sensor noise only.
    color : bool
        BGR output if True, else grey.
    clean : bool
        No shading, blur or noise (for exactness tests: flat colours on exact polygons).
    happy : float
        Happy intensity 0..1 (draws smile folds and teeth shading cues that have no landmarks).

    Returns
    -------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
    landmarks : ndarray, shape (68, 2), float32
        Pixel positions, exactly the points the features were drawn through.
    """
    model = model or load_shape_model()
    h, w = size
    depth = model.depth
    parts = _aux_points(shape, ident)
    pts = project(np.concatenate([np.column_stack([shape, depth])] + list(parts.values())), None,
                  scene)
    lm = pts[:68]
    aux, k = {}, 68
    for name, v in parts.items():
        aux[name], k = pts[k:k + len(v)], k + len(v)
    img = background.copy()
    skin, iod = ident.skin, scene.iod

    # hair behind the head, neck and clothes, ears
    if ident.hair_style in (1, 2):
        _fill(img, np.concatenate([aux["hair_sides"][[3]], aux["hair_outer"], aux["hair_sides"][[0]]]),
              _col(ident.hair * 0.85))
    neck = aux["neck"]
    _fill(img, neck[[2, 3, 4, 5, 6, 7]], _col(ident.clothing))
    _fill(img, np.concatenate([neck[[0, 1, 2]], neck[[7]]]), _col(skin * 0.78))
    for e in aux["ears"]:
        cv2.ellipse(img, (int(e[0] * _ONE), int(e[1] * _ONE)),
                    (int(0.11 * iod * _ONE), int(0.27 * iod * _ONE)), float(scene.pose[2]), 0, 360,
                    _col(skin * 0.85), -1, _AA, _SHIFT)
    # the face: jaw line 0..16 closed over the forehead arc
    face_poly = np.concatenate([lm[0:17], aux["arc"][1:-1]])
    _fill(img, face_poly, _col(skin))
    # hair on top: outer arc down to the temples, hairline inside
    if ident.hair_style != 3:
        cap = np.concatenate([aux["hair_outer"], aux["hairline"][::-1]])
        _fill(img, cap, _col(ident.hair))
    if not clean and happy > 0.15:
        # smile folds from the nose wings past the mouth corners (no landmarks: shading cue)
        for wing, corner, sgn in ((31, 48, -1), (35, 54, 1)):
            p0 = lm[wing] + np.array([sgn * 0.08 * iod, -0.02 * iod])
            p2 = lm[corner] + np.array([sgn * 0.1 * iod, 0.1 * iod])
            p1 = 0.5 * (p0 + p2) + np.array([sgn * 0.1 * iod, 0.0])
            cv2.polylines(img, [_pts(np.array([p0, p1, p2]))], False,
                          _col(skin * (1 - 0.3 * happy)), 1, _AA, _SHIFT)

    # eyes: whites clipped to the eyelid polygon, iris and pupil, lash line on the upper lid
    sclera = np.clip(0.45 * skin + 0.55 * np.array([225, 230, 235]), 0, 255) * 0.8
    for idx in (EYE_R, EYE_L):
        poly = lm[idx]
        c = poly.mean(axis=0) + scene.gaze * iod
        r = 0.11 * iod

        def draw_eye(layer, off, c=c, r=r):
            layer[:] = np.asarray(_col(sclera), dtype=np.uint8)
            cc = c - off
            cv2.circle(layer, (int(cc[0] * _ONE), int(cc[1] * _ONE)), int(r * _ONE),
                       _col(ident.iris), -1, _AA, _SHIFT)
            cv2.circle(layer, (int(cc[0] * _ONE), int(cc[1] * _ONE)), int(0.45 * r * _ONE),
                       (15, 15, 15), -1, _AA, _SHIFT)
        _composite(img, poly, draw_eye)
        # lash line: a crescent on the upper lid that tapers to nothing at the corners, so the
        # eye still ends exactly at its corner points
        upper = poly[[0, 1, 2, 3]]
        d = upper[3] - upper[0]
        nrm = np.array([d[1], -d[0]]) / (np.hypot(*d) + 1e-9)  # perpendicular, pointing up
        lash = upper[[2, 1]] + nrm * (0.09 * iod)
        _fill(img, np.concatenate([upper, lash]), (20, 20, 25))
        lower = poly[[3, 4, 5, 0]]
        _fill(img, np.concatenate([lower, lower[[2, 1]] + nrm * (0.04 * iod)]), _col(skin * 0.55))

    # brows: a tapered band centred on the brow points
    for idx in (np.arange(17, 22), np.arange(22, 27)):
        p = lm[idx]
        t = ident.brow_thickness * iod * np.array([0.55, 0.9, 1.0, 0.9, 0.65])
        if idx[0] == 22:
            t = t[::-1]
        nrm = np.array([0.0, 1.0])
        top = p - 0.5 * t[:, None] * nrm
        bot = p + 0.5 * t[:, None] * nrm
        _fill(img, np.concatenate([top, bot[::-1]]), _col(ident.brow))

    # nose: a lit ridge along the bridge 27-30 with a faint shadow beside it, base line through
    # 31-35, nostrils above it
    ridge = lm[27:31]
    side = np.array([0.07 * iod, 0.0]) * (1.0 if scene.light[0] <= 0 else -1.0)
    cv2.polylines(img, [_pts(ridge[1:] + side)], False, _col(skin * 0.86), 1, _AA, _SHIFT)
    cv2.polylines(img, [_pts(ridge)], False, _col(skin * 1.07 + 5), max(1, int(round(iod / 18))),
                  _AA, _SHIFT)
    cv2.polylines(img, [_pts(lm[31:36])], False, _col(skin * 0.6), 1, _AA, _SHIFT)
    for a, b in ((31, 32), (34, 35)):
        c = 0.5 * (lm[a] + lm[b]) - np.array([0, 0.03 * iod])
        cv2.ellipse(img, (int(c[0] * _ONE), int(c[1] * _ONE)),
                    (int(0.055 * iod * _ONE), int(0.03 * iod * _ONE)), float(scene.pose[2]), 0, 360,
                    _col(skin * 0.3), -1, _AA, _SHIFT)

    # mouth: lower lip = outer polygon, upper lip darker, opening 60-67 dark with teeth
    outer = lm[LIP_OUTER]
    _fill(img, outer, _col(ident.lip))
    upper_lip = np.concatenate([lm[48:55], lm[[64, 63, 62, 61, 60]]])
    _fill(img, upper_lip, _col(ident.lip * 0.85))
    inner = lm[LIP_INNER]
    gap = float(np.mean(lm[[67, 66, 65], 1] - lm[[61, 62, 63], 1]))
    if gap > 0.6:
        def draw_mouth(layer, off, gap=gap):
            layer[:] = np.asarray(_col(skin * 0.12), dtype=np.uint8)
            top = lm[[60, 61, 62, 63, 64]] - off
            teeth = np.concatenate([top, (top + np.array([0, min(0.45 * gap, 0.09 * iod)]))[::-1]])
            _fill(layer, teeth, TEETH)
        _composite(img, inner, draw_mouth)
    else:
        cv2.polylines(img, [_pts(inner)], True, _col(skin * 0.25), 1, _AA, _SHIFT)

    # glasses (per person) or sunglasses (per image, CMU style)
    if ident.glasses or scene.sunglasses:
        _glasses(img, lm, scene, ident, dark=scene.sunglasses)

    if not color:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)  # shading is per pixel, so grey first is exact
    if clean:
        return img, lm.astype(np.float32)
    out = _shade(img, lm, aux, scene)
    if scene.blur > 0.05:
        out = cv2.GaussianBlur(out, (0, 0), scene.blur)
    if scene.noise > 0:
        out += rng.standard_normal(out.shape, dtype=np.float32) * np.float32(scene.noise)
    np.clip(out, 0, 255, out=out)
    out += 0.5
    return out.astype(np.uint8), lm.astype(np.float32)


def _glasses(img, lm, scene, ident, dark):
    iod = scene.iod
    frame = (25, 25, 30) if dark else _col(np.array([40, 40, 45]) * ident.glasses_size)
    thick = max(1, int(round(iod / 22)))
    centres = [lm[EYE_R].mean(axis=0), lm[EYE_L].mean(axis=0)]
    ax = (int(0.27 * iod * ident.glasses_size * _ONE), int(0.19 * iod * ident.glasses_size * _ONE))
    for c in centres:
        cc = (int(c[0] * _ONE), int(c[1] * _ONE))
        if dark:
            cv2.ellipse(img, cc, ax, float(scene.pose[2]), 0, 360, (28, 26, 24), -1, _AA, _SHIFT)
        cv2.ellipse(img, cc, ax, float(scene.pose[2]), 0, 360, frame, thick, _AA, _SHIFT)
    d = centres[1] - centres[0]
    u = d / (np.hypot(*d) + 1e-9)
    r = 0.27 * iod * ident.glasses_size
    p0, p1 = centres[0] + u * r, centres[1] - u * r
    cv2.line(img, tuple(_pts(p0).ravel()), tuple(_pts(p1).ravel()), frame, thick, _AA, _SHIFT)
    for c, edge, sgn in ((centres[0], lm[0], -1), (centres[1], lm[16], 1)):
        q0 = c + sgn * u * r
        cv2.line(img, tuple(_pts(q0).ravel()), tuple(_pts(edge).ravel()), frame, thick, _AA, _SHIFT)


def _shade(img, lm, aux, scene):
    """Lighting and the soft appearance cues (sockets, cheeks, nose bridge) as one multiplier,
    computed on the face's bounding box only. Returns the lit image as float32."""
    iod = scene.iod
    h, w = img.shape[:2]
    out = img.astype(np.float32)
    out *= np.float32(scene.ambient)
    poly = np.concatenate([lm[0:17], aux["arc"][1:-1]])
    x0, y0 = np.maximum(np.floor(poly.min(axis=0)).astype(int) - 1, 0)
    x1, y1 = np.minimum(np.ceil(poly.max(axis=0)).astype(int) + 2, [w, h])
    if x1 <= x0 or y1 <= y0:
        return out
    off = np.array([x0, y0], dtype=float)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    _fill(mask, poly - off, 255)
    xs = np.arange(x0, x1, dtype=np.float32)
    ys = np.arange(y0, y1, dtype=np.float32)
    # head as an ellipsoid lit by a directional light, centred between brows and chin
    centre = 0.5 * (lm[27] + lm[8])
    rx = 0.5 * (lm[16, 0] - lm[0, 0]) * 1.05
    ry = 0.65 * (lm[8, 1] - aux["arc"][6, 1])
    u = ((xs - np.float32(centre[0])) * np.float32(1.0 / rx))[None, :]
    v = ((ys - np.float32(centre[1])) * np.float32(1.0 / ry))[:, None]
    nz = np.sqrt(np.clip(1.0 - u * u - v * v, 0.05, 1.0))
    L = scene.light.astype(np.float32)
    # wrapped Lambert (n.L + 0.5) / 1.5: a soft terminator, as skin scatters light under its surface
    lam = np.clip((L[0] * u + L[1] * v + L[2] * nz + 0.5) * np.float32(1 / 1.5), 0.0, 1.0)
    k = np.float32(scene.light_strength)
    face = (1.0 - k) + (k * 1.2) * lam
    # soft cues: sockets and the under-brow dark, cheeks and nose bridge lit, shadow under the nose
    for e in (lm[EYE_R].mean(axis=0), lm[EYE_L].mean(axis=0)):
        face -= _gauss(xs, ys, e + np.array([0, -0.05 * iod]), 0.25 * iod, 0.16 * iod, 0.36)
    for c in (0.5 * (lm[3] + lm[31]), 0.5 * (lm[13] + lm[35])):
        face += _gauss(xs, ys, c + np.array([0, -0.045 * iod]), 0.22 * iod, 0.2 * iod, 0.15)
    face += _gauss(xs, ys, 0.5 * (lm[27] + lm[30]), 0.07 * iod, 0.3 * iod, 0.10)
    face -= _gauss(xs, ys, 0.5 * (lm[33] + lm[51]), 0.2 * iod, 0.05 * iod, 0.10)
    face -= 1.0
    face *= mask.astype(np.float32) * np.float32(1.0 / 255.0)
    face += 1.0
    roi = out[y0:y1, x0:x1]
    roi *= face if roi.ndim == 2 else face[..., None]
    return out
