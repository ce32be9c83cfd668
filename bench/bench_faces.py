"""Synthetic-face rendering speed (one core) and Haar detectability; prints JSON.

Peer: matplotlib's Agg rasteriser drawing the same faces' landmark polygons (face outline, eyes,
brows, nose, lips — flat fills, no shading, blur or noise) at the same size, in the same run. The
ratio is emoreact faces/s over matplotlib faces/s, both per CPU second of this single-threaded
process (``time.process_time``), so other jobs on a shared machine do not skew it; wall-clock rates
are printed too.

    .venv/bin/python bench/bench_faces.py [--n 600] [--size 128]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from emoreact.pipeline.faces import PrepareSettings, render_dataset  # noqa: E402
from emoreact.pipeline.streams import stream  # noqa: E402


def _matplotlib_faces(landmarks: np.ndarray, size: int) -> float:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.patches import Polygon

    fig = Figure(figsize=(1, 1), dpi=size)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    t0 = time.perf_counter()
    for lm in landmarks:
        ax.clear()
        ax.set_xlim(0, size)
        ax.set_ylim(size, 0)
        ax.axis("off")
        ax.add_patch(Polygon(lm[0:17], closed=True, fc="0.8", ec="none"))
        for idx, colour in ((slice(36, 42), "1.0"), (slice(42, 48), "1.0"),
                            (slice(48, 60), "0.5"), (slice(60, 68), "0.1")):
            ax.add_patch(Polygon(lm[idx], closed=True, fc=colour, ec="0.1", lw=0.5))
        for idx in (slice(17, 22), slice(22, 27), slice(27, 31), slice(31, 36)):
            ax.plot(lm[idx, 0], lm[idx, 1], color="0.2", lw=1.5)
        canvas.draw()
        np.asarray(canvas.buffer_rgba())[..., 0].copy()
    return len(landmarks) / (time.perf_counter() - t0)


def _haar_rate(images: np.ndarray, boxes: np.ndarray) -> tuple[float, float]:
    casc = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    hits = 0
    t0 = time.perf_counter()
    for img, (bx, by, bw, bh) in zip(images, boxes):
        found = casc.detectMultiScale(img, scaleFactor=1.1, minNeighbors=3, minSize=(24, 24))
        cx, cy = bx + bw / 2, by + bh / 2
        hits += any(x <= cx <= x + w and y <= cy <= y + h and 0.6 <= w / bw <= 2.2
                    for x, y, w, h in found)
    return hits / len(images), (time.perf_counter() - t0) / len(images) * 1e3


def _corner_offsets(n: int = 40) -> dict:
    """Landmark exactness on clean renders (no shading, blur or noise; random pose and level):
    the outermost at-least-half lip-covered pixel centre in the rows through each lip corner,
    minus the stored corner x (positive = the drawn lip reaches beyond the point)."""
    from dataclasses import replace

    from emoreact.pipeline.faces import make_identity, render_one, sample_scene

    rng = np.random.default_rng(0)
    errs = []
    for seed in range(n):
        ident = replace(make_identity(100 + seed), glasses=0)
        srng = np.random.default_rng(seed)
        scene = sample_scene(srng, PrepareSettings(), (128, 128))
        scene.pose, scene.sunglasses = rng.uniform(-12, 12, 3), False
        bg = np.zeros((128, 128, 3), np.uint8)
        bg[:] = (0, 255, 0)
        img, lm = render_one(ident, None, float(rng.uniform(1, 5)), scene, (128, 128), bg, srng,
                             color=True, clean=True)
        contrast = np.abs(ident.skin - ident.lip).sum()
        for corner, step in ((48, -1), (54, 1)):
            x, y = lm[corner]
            rows = img[int(round(y)) - 1:int(round(y)) + 2].astype(float)
            xs = np.arange(int(round(x)) - 8 * step, int(round(x)) + 5 * step, step)
            cov = (np.abs(rows[:, xs] - ident.skin).sum(axis=2) / contrast).max(axis=0)
            errs.append((xs[np.flatnonzero(cov > 0.5)[-1]] - x) * step)
    e = np.array(errs)
    return {"n": int(len(e)), "mean_px": round(float(e.mean()), 3), "sd_px": round(float(e.std()), 3),
            "max_abs_px": round(float(np.abs(e).max()), 3)}


def _shape_comparison(gen: np.ndarray, folder: str) -> dict:
    """Procrustes statistics of generator landmarks vs the real .pts faces (all, and the
    near-frontal half whose yaw mode lies within the generator's +-2 sd)."""
    from emoreact.pipeline.faces import shape_statistics
    from emoreact.pipeline.faces._shape import align_to, build_shape_modes
    from emoreact.pipeline.faces.build_modes import load_pts_folder

    real, _ = load_pts_folder(folder)
    r4 = lambda v: [round(float(x), 4) for x in v]  # noqa: E731
    out = {}
    ref = build_shape_modes(real, n_modes=8, mirror=False)
    yaw_real = (align_to(real, ref["mean"]) - ref["mean"]).reshape(len(real), -1) @ \
        ref["modes"][0].ravel()
    yaw_gen = (align_to(gen.astype(float), ref["mean"]) - ref["mean"]).reshape(len(gen), -1) @ \
        ref["modes"][0].ravel()
    frontal = np.abs(yaw_real) < 2 * yaw_gen.std()
    for name, subset in (("all_real", real), ("near_frontal_real", real[frontal])):
        st = shape_statistics(gen, subset)
        out[name] = {
            "n_real": int(len(subset)),
            "mean_shape_rms_distance_iod": round(st["mean_distance"], 4),
            "mean_distance_by_group_iod": {k: round(v, 4) for k, v in
                                           st["mean_distance_by_group"].items()},
            "real_mode_variance_iod2": r4(st["reference_variance"]),
            "generator_mode_variance_iod2": r4(st["variance"]),
            "variance_ratio": r4(st["variance_ratio"]),
            "total_variance_real_iod2": round(st["reference_total_variance"], 4),
            "total_variance_generator_iod2": round(st["total_variance"], 4),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=600, help="faces timed")
    ap.add_argument("--size", type=int, default=128)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    per = 30
    timed = PrepareSettings(subjects=max(1, args.n // per), images_per_subject=per,
                            image_size=args.size)
    # warm-up (imports, caches)
    render_dataset(settings=timed.replace(subjects=1), rng=np.random.default_rng(99))
    t0, c0 = time.perf_counter(), time.process_time()
    ds = render_dataset(settings=timed, rng=np.random.default_rng(0))
    ours = ds.n / (time.perf_counter() - t0)
    ours_cpu = ds.n / (time.process_time() - c0)
    c0 = time.process_time()
    peer = _matplotlib_faces(ds.landmarks[:200], args.size)
    peer_cpu = 200 / (time.process_time() - c0)
    c0 = time.process_time()
    col = render_dataset(settings=timed.replace(subjects=max(1, timed.subjects // 3), color=True),
                         rng=np.random.default_rng(0))
    col_cpu = col.n / (time.process_time() - c0)
    # the `emoreact prepare` data set (seed 0) at this size
    default = render_dataset(settings=PrepareSettings(image_size=args.size),
                             rng=stream(0, "prepare.faces"))
    test = default.indices("test")
    rate, ms = _haar_rate(default.images[test], default.box[test])
    all_rate, _ = _haar_rate(default.images, default.box)
    real = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "faces", "images")
    shapes = _shape_comparison(default.landmarks, real) if os.path.isdir(real) else "skipped"
    print(json.dumps({
        "bench": "faces",
        "image_size": args.size,
        "faces_timed": int(ds.n),
        "emoreact_faces_per_s_wall": round(ours, 1),
        "emoreact_faces_per_cpu_s": round(ours_cpu, 1),
        "emoreact_colour_faces_per_cpu_s": round(col_cpu, 1),
        "matplotlib_polygons_faces_per_s_wall": round(peer, 1),
        "matplotlib_polygons_faces_per_cpu_s": round(peer_cpu, 1),
        "ratio_vs_matplotlib_cpu": round(ours_cpu / peer_cpu, 2),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "haar_test_faces": int(len(test)),
        "haar_detection_rate_test": round(rate, 4),
        "haar_detection_rate_all": round(all_rate, 4),
        "haar_ms_per_face": round(ms, 2),
        "lip_corner_edge_offset": _corner_offsets(),
        "shape_statistics_vs_real": shapes,
    }, indent=1))


if __name__ == "__main__":
    main()
