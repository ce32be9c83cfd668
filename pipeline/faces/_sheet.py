"""Contact sheet: a PNG grid of sample faces with their landmarks, level and class."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..dataset import EXPRESSIONS, SPLITS, FaceDataset
from ..errors import InputError

__all__ = ["contact_sheet"]

_GROUP_COLOURS = [  # BGR per landmark group: jaw, brows, nose, eyes, lips
    (slice(0, 17), (0, 200, 255)), (slice(17, 27), (255, 120, 0)), (slice(27, 36), (0, 255, 0)),
    (slice(36, 48), (255, 0, 255)), (slice(48, 68), (0, 0, 255)),
]


def _sample_rows(ds: FaceDataset, n: int, rng: np.random.Generator | None) -> np.ndarray:
    """Rows sorted by level (unknown levels, i.e. other classes, last), spread over the range."""
    if ds.n <= n:
        idx = np.arange(ds.n)
    elif rng is None:
        idx = np.linspace(0, ds.n - 1, n).round().astype(int)
    else:
        idx = np.sort(rng.choice(ds.n, size=n, replace=False))
    lv = np.where(np.isfinite(ds.level[idx]), ds.level[idx], 9.0)
    return idx[np.lexsort((ds.label[idx], lv))]


def contact_sheet(ds: FaceDataset, path: str | os.PathLike, n: int = 48,
                  rng: np.random.Generator | None = None, cols: int = 8, scale: int = 2) -> Path:
    """Write a PNG grid of ``n`` sample faces, landmarks drawn, captioned with level and class.

    Parameters
    ----------
    ds : FaceDataset
    path : path-like
        Destination PNG.
    n : int
        Number of faces (rows are spread evenly over the data set unless ``rng`` is given).
    rng : numpy.random.Generator, optional
        Pick the faces at random instead.
    cols : int
    scale : int
        Upscaling of each face (so landmarks and text stay legible).

    Returns
    -------
    Path
    """
    if ds.n == 0:
        raise InputError("contact sheet: the data set is empty")
    idx = _sample_rows(ds, n, rng)
    h, w = ds.image_size
    th, tw = h * scale, w * scale
    cap = 28
    rows = int(np.ceil(len(idx) / cols))
    sheet = np.full((rows * (th + cap), min(cols, len(idx)) * tw, 3), 255, np.uint8)
    for k, i in enumerate(idx):
        img = ds.images[i]
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
        img = cv2.resize(img, (tw, th), interpolation=cv2.INTER_NEAREST)
        if ds.has_landmarks[i]:
            p = ds.landmarks[i] * scale + (scale - 1) / 2.0
            for sl, colour in _GROUP_COLOURS:
                for q in p[sl]:
                    cv2.circle(img, (int(round(q[0] * 16)), int(round(q[1] * 16))), 16 * 1,
                               colour, -1, cv2.LINE_AA, 4)
        r, c = divmod(k, cols)
        y0, x0 = r * (th + cap), c * tw
        sheet[y0:y0 + th, x0:x0 + tw] = img
        lv = "" if not np.isfinite(ds.level[i]) else f"L{ds.level[i]:.2f} "
        cls = EXPRESSIONS[ds.label[i]] if ds.label[i] >= 0 else "?"
        cv2.putText(sheet, f"{lv}{cls}", (x0 + 3, y0 + th + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38,
                    (0, 0, 0), 1, cv2.LINE_AA)
        extra = f"s{ds.subject[i]} {SPLITS[ds.split[i]]}" + (" G" if ds.glasses[i] == 1 else
                                                              " SG" if ds.glasses[i] == 2 else "")
        cv2.putText(sheet, extra, (x0 + 3, y0 + th + 24), cv2.FONT_HERSHEY_SIMPLEX, 0.33,
                    (90, 90, 90), 1, cv2.LINE_AA)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial.png")
    if not cv2.imwrite(str(tmp), sheet):
        raise InputError(f"{out}: cannot write the contact sheet")
    os.replace(tmp, out)
    return out
