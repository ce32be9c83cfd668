"""Accuracy and speed of emoreact's AAM against menpofit (HolisticAAM, Wiberg-IC and
ProjectOut-IC) and dlib's 68-point ERT predictor, on the same images and initialisations.

Data:
  synthetic  the default ``[prepare]`` synthetic set (held-out test subjects vs exact landmarks);
             emoreact and menpofit are built on its train split
  real       the 140 faces in ``../shared/faces/images`` (imported 128×128 grey; their landmarks
             are dlib's predictions, so errors are *agreement with dlib*); emoreact and menpofit
             are built on the real train split and tested on val+test
Initialisations, identical for every method: ``haar`` — the OpenCV Haar box (faces without a
detection are left out for all), turned into a shape by emoreact's learned box template (the AAMs)
or passed as the box itself (dlib); ``perturbed`` — the mean shape placed on the truth by a
similarity, then moved by scale N(0, 5 %), rotation N(0, 4°) and shift N(0, 4 %) of the face size
(dlib gets the box whose template shape best matches that init).

Peers run in their own venvs under ``bench/.peers/`` created here: menpofit
(``numpy<2 scipy<1.14 menpo==0.11.1 menpofit==0.7.1``) and dlib (``dlib-bin``, model from Debian's
``libdlib-data``). If one cannot be installed the reason is printed and the rest still runs.

Also: build time and peak memory (child-process max RSS) of ``emoreact`` model building for the
default set and for 10× more faces (``--no-scaling`` skips it).

Prints one JSON object (also written to ``bench/results/bench_aam.json``). Usage: ``python bench/bench_aam.py [--quick] [--no-scaling] [--no-peers]``
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _peers import (DLIB_MODEL, DLIB_PKGS, DLIB_WORKER, MENPOFIT_PKGS, MENPOFIT_WORKER,  # noqa: E402,F401
                    PEERS, REAL, RESULTS, THRESHOLDS, ensure_dlib_model, ensure_venv, summary)


def box_for_shape(model, shape: np.ndarray) -> np.ndarray:
    """The box (x, y, w, h) whose template init best matches ``shape`` (least squares, w = h)."""
    T = model.box_template
    # shape ≈ T * w + (x, y): linear least squares in (w, x, y)
    A = np.zeros((T.size, 3))
    A[:, 0] = T.ravel()
    A[0::2, 1] = 1
    A[1::2, 2] = 1
    w, x, y = np.linalg.lstsq(A, shape.ravel(), rcond=None)[0]
    return np.array([x, y, w, w])


def evaluate(name: str, ds_train, ds_test, settings, peers: dict, rng, args) -> dict:
    from emoreact.pipeline import aam

    tr = ds_train.indices("train")
    va = ds_train.indices("val")
    t0 = time.perf_counter()
    model = aam.build_aam(ds_train.images[tr], ds_train.landmarks[tr], settings,
                          np.random.default_rng(3),
                          val_images=ds_train.images[va] if va.size else None,
                          val_landmarks=ds_train.landmarks[va] if va.size else None)
    build_s = time.perf_counter() - t0
    test = ds_test
    idx_all = np.arange(test.n)
    truth = test.landmarks.astype(np.float64)
    # Haar inits, same for all
    boxes, idx_h = [], []
    detector = model.detector
    for i in idx_all:
        found = detector(test.images[i])
        j = aam.match_box(found, truth[i])
        if j >= 0:
            boxes.append(found[j])
            idx_h.append(i)
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    idx_h = np.asarray(idx_h, int)
    init_h = np.stack([aam.init_shape_from_box(model, b) for b in boxes]) if len(idx_h) else np.zeros((0, 68, 2))
    errs = np.column_stack([rng.normal(0, 0.05, test.n), rng.normal(0, np.deg2rad(4), test.n),
                            rng.normal(0, 0.04, (test.n, 2))])
    init_p = aam.perturbed_inits(model.mean_shape, truth, errs, rng, jitter=0.0)
    box_p = np.stack([box_for_shape(model, s) for s in init_p])
    out = {"faces": int(test.n), "haar_detected": int(len(idx_h)), "emoreact_build_s": round(build_s, 2),
           "emoreact_plan": [p["algorithm"] for p in model.plan], "methods": {}}
    inits = {"haar": (idx_h, init_h, boxes), "perturbed": (idx_all, init_p, box_p)}
    plans = {"emoreact": None,
             "emoreact_poic": aam.fit_plan(model, settings.replace(algorithm="poic")),
             "emoreact_aic": aam.fit_plan(model, settings.replace(algorithm="aic"))}
    for mname, plan in plans.items():
        for kind, (idx, ini, _) in inits.items():
            pred = np.zeros((len(idx), model.n_points, 2))
            ms = np.zeros(len(idx))
            for j, (i, s0) in enumerate(zip(idx, ini)):
                r = aam.fit_aam(model, test.images[i], s0, plan=plan)
                pred[j], ms[j] = r.landmarks, r.time_ms
            out["methods"].setdefault(mname, {})[kind] = summary(pred, truth[idx], ms)
    io = RESULTS / f"aam_{name}_io.npz"
    RESULTS.mkdir(parents=True, exist_ok=True)
    sm = model.scales
    np.savez(io, train_images=ds_train.images[tr], train_landmarks=ds_train.landmarks[tr],
             test_images=test.images, diagonal=model.diagonal,
             n_shape=[model.n_shape] * len(sm), n_appearance=[s.tex_modes.shape[1] for s in sm],
             init_haar=init_h, idx_haar=idx_h, init_perturbed=init_p, idx_perturbed=idx_all,
             box_haar=boxes, box_perturbed=box_p)
    for peer, (py, script, extra) in peers.items():
        if py is None:
            continue
        res_path = RESULTS / f"aam_{name}_{peer}.npz"
        t0 = time.perf_counter()
        r = subprocess.run([str(py), str(script), str(io), str(res_path), *extra],
                           capture_output=True, text=True)
        if r.returncode:
            out.setdefault("peer_errors", {})[peer] = r.stderr.strip()[-600:]
            continue
        res = np.load(res_path)
        if "build_s" in res:
            out[f"{peer}_build_s"] = round(float(res["build_s"]), 2)
        for key in res.files:
            if key.endswith("/landmarks"):
                meth, kind, _ = key.split("/")
                idx = inits[kind][0]
                out["methods"].setdefault(meth, {})[kind] = summary(res[key], truth[idx],
                                                                    res[f"{meth}/{kind}/ms"])
        out.setdefault("peer_seconds", {})[peer] = round(time.perf_counter() - t0, 1)
    # ratios against emoreact's default
    base = out["methods"]["emoreact"]
    for meth, kinds in out["methods"].items():
        for kind, s in kinds.items():
            if meth != "emoreact" and kind in base:
                s["ms_ratio_vs_emoreact"] = round(s["ms_median"] / max(base[kind]["ms_median"], 1e-9), 2)
                s["nme_ratio_vs_emoreact"] = round(s["nme_mean"] / max(base[kind]["nme_mean"], 1e-9), 3)
    return out


def build_child(path: str) -> None:
    """Child process: build from a dataset.h5 with the default config; print seconds and peak RSS."""
    from emoreact.pipeline import aam
    from emoreact.pipeline.dataset import read_dataset

    t0 = time.perf_counter()
    ds = read_dataset(path)
    tr, va = ds.indices("train"), ds.indices("val")
    t1 = time.perf_counter()
    aam.build_aam(ds.images[tr], ds.landmarks[tr], aam.FitAAMSettings(), np.random.default_rng(3),
                  val_images=ds.images[va], val_landmarks=ds.landmarks[va])
    t2 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"faces": int(ds.n), "train_faces": int(tr.size), "read_s": round(t1 - t0, 2),
                      "build_s": round(t2 - t1, 2), "peak_rss_mb": round(peak, 1),
                      "images_mb": round(ds.images.nbytes / 2**20, 1)}))


def scaling(prepare, factor: int) -> dict:
    """Build time and peak memory for the synthetic set of ``prepare`` (PrepareSettings) and for
    ``factor`` times its subjects."""
    from emoreact.pipeline.dataset import write_dataset
    from emoreact.pipeline.faces import render_dataset

    out = {}
    for mult in (1, factor):
        c = prepare.replace(subjects=int(prepare.subjects) * mult)
        path = RESULTS / f"aam_scaling_{mult}x.h5"
        if not path.exists():
            ds = render_dataset(settings=c, rng=np.random.default_rng(1))
            write_dataset(path, ds, config={"prepare": c.as_config()}, seed=0)
            del ds
        r = subprocess.run([sys.executable, __file__, "_build", str(path)], capture_output=True, text=True)
        out[f"{mult}x"] = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else \
            {"error": r.stderr.strip()[-500:]}
    return out


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "_build":
        build_child(sys.argv[2])
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer synthetic subjects (10) for a smoke run")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--no-real", action="store_true")
    args = ap.parse_args()

    from emoreact.pipeline.aam import FitAAMSettings
    from emoreact.pipeline.faces import PrepareSettings, render_dataset
    from emoreact.pipeline.importers import import_dataset

    settings = FitAAMSettings()                # the [fit_aam] defaults, as `emoreact fit-aam`
    report: dict = {"bench": "aam", "peers": {}}
    peers: dict = {}
    if not args.no_peers:
        PEERS.mkdir(parents=True, exist_ok=True)
        (PEERS / "menpofit_worker.py").write_text(MENPOFIT_WORKER)
        (PEERS / "dlib_worker.py").write_text(DLIB_WORKER)
        py, why = ensure_venv("menpofit", MENPOFIT_PKGS, "menpofit")
        report["peers"]["menpofit"] = why
        peers["menpofit"] = (py, PEERS / "menpofit_worker.py", [])
        py, why = ensure_venv("dlib", DLIB_PKGS, "dlib")
        model_state = ensure_dlib_model()
        report["peers"]["dlib"] = why if why != "ok" else ("ok" if model_state == "ok" else model_state)
        peers["dlib"] = (py if why == "ok" and model_state == "ok" else None, PEERS / "dlib_worker.py",
                         [str(DLIB_MODEL)])
        for k, v in report["peers"].items():
            if v != "ok":
                print(f"bench_aam: peer {k} unavailable: {v}", file=sys.stderr)
    prep = PrepareSettings(subjects=10) if args.quick else PrepareSettings()
    ds = render_dataset(settings=prep, rng=np.random.default_rng(1))
    report["synthetic"] = evaluate("synthetic", ds, ds.select(ds.indices("test")), settings, peers,
                                   np.random.default_rng(11), args)
    if not args.no_real:
        if REAL.is_dir():
            real = import_dataset(kind="pts", folder=REAL, settings=PrepareSettings(),
                                  rng=np.random.default_rng(0))
            held = np.concatenate([real.indices("val"), real.indices("test")])
            report["real"] = evaluate("real", real, real.select(held), settings, peers,
                                      np.random.default_rng(12), args)
            report["real"]["note"] = "landmarks are dlib predictions: NME here is agreement with dlib"
        else:
            report["real"] = {"skipped": f"{REAL} not found"}
    if not args.no_scaling:
        report["build_scaling"] = scaling(prep, 10)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "bench_aam.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
