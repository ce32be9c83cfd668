"""Rebuild ``datasets/face_shape_modes.npz`` from a folder of real iBUG ``.pts`` files.

    python -m emoreact.pipeline.faces.build_modes ../shared/faces/images datasets/face_shape_modes.npz

The file holds only numbers (mean shape, PCA modes, eigenvalues, and the real set's Procrustes
statistics used in the generator's comparison); no image or landmark set is stored.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..importers import read_pts
from ._shape import N_POINTS, build_shape_modes


def load_pts_folder(folder: str | Path) -> tuple[np.ndarray, list[str]]:
    """All 68-point ``.pts`` shapes in ``folder`` (sorted by name) -> ((n, 68, 2), names)."""
    files = sorted(Path(folder).glob("*.pts"))
    if not files:
        raise InputError(f"{folder}: no .pts files")
    shapes, names = [], []
    for f in files:
        pts = read_pts(f).astype(np.float64)
        if pts.shape[0] != N_POINTS:
            raise InputError(f"{f}: {pts.shape[0]} points, expected {N_POINTS}")
        shapes.append(pts)
        names.append(f.stem)
    return np.stack(shapes), names


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    shapes, _ = load_pts_folder(argv[0])
    model = build_shape_modes(shapes, n_modes=12, mirror=True)
    real = build_shape_modes(shapes, n_modes=12, mirror=False)
    np.savez_compressed(
        argv[1],
        mean=model["mean"].astype(np.float32),
        modes=model["modes"].astype(np.float32),
        variances=model["variances"].astype(np.float32),
        total_variance=np.float32(model["total_variance"]),
        n_faces=np.int32(model["n_faces"]),
        real_mean=real["mean"].astype(np.float32),
        real_variances=real["variances"].astype(np.float32),
        real_total_variance=np.float32(real["total_variance"]),
    )
    print(f"{argv[1]}: {model['n_faces']} faces, variances {np.round(model['variances'], 4)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
