"""How much of ``emoreact react``'s reading of a real talker is the emotion network's training seed:
the shipped network's recipe trained with seeds 0..K-1, each reacting to the real test video and
to the synthetic video; prints one JSON object (also written to
``bench/results/bench_emotion_seeds.json``).

The shipped ``model.h5`` is one draw: ``emoreact train`` with the default seed on the default
synthetic features. Differential Evolution from another seed gives a network that is as good on
the synthetic data (held-out MAE, synthetic-video MAE) but may read a real person differently, so
a gesture count on one real video measured with one network says little about the next network,
or about a change to the training data. This bench measures the spread, and with ``--set`` it
measures a candidate change over the same seeds (compare the means, not one seed's count).

Steps, each the product's own command in a scratch folder (single-threaded BLAS):

1. ``emoreact [--config OVERLAY] prepare`` and ``fit-aam`` (the shipped recipe's synthetic data and
   features; ``--set SECTION.KEY=VALUE`` goes into OVERLAY), ``prepare video`` (the synthetic
   video with its true levels);
2. for each seed k: ``emoreact --seed k train`` on those features: held-out (test split) MAE;
3. for each seed: ``react`` of the real video with ``--model`` (the shipped real-face AAM, or
   ``--aam FILE``, e.g. ``bench_real_faces.py --save-video-fold``'s model that never saw the
   talker; default settings): trusted share, smoothed level mean / sd, gestures; and ``react`` of
   the synthetic
   video with ``--aam`` (the synthetic-built AAM) and ``--model``: MAE of the smoothed level
   against the truth and its gestures.

A seed's network differs from the shipped one only by its draw, so the real video's gestures over
the seeds are the honest figure for "how often does the robot react to this neutral talker".

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_emotion_seeds.py [--seeds 6]
        [--set prepare.speech_max=0.2 ...] [--aam FILE] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _peers import RESULTS  # noqa: E402
from bench_real_faces import (VIDEO, _attr, emoreact_command, parse_sets, r4,  # noqa: E402
                              reaction_summary, run_react, write_config)

REPO = HERE.parent


def log(msg: str) -> None:
    print(f"[bench_emotion_seeds {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def emoreact(out: Path, *args: str, config: Path | None = None, seed: int | None = None) -> None:
    """Run one product command; raise with its last error line when it fails."""
    cmd = [*emoreact_command(), "--quiet"]
    cmd += [*(["--config", str(config)] if config else []), *(["--seed", str(seed)] if seed is not None else [])]
    cmd += ["--out", str(out), *args]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
    if r.returncode:
        lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()] or [f"exit {r.returncode}"]
        raise SystemExit(f"bench_emotion_seeds: `emoreact {' '.join(args)}` failed: {lines[-1]}")


def spread(values: list[float | int | None]) -> dict:
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if not v.size:
        return {}
    return {"mean": r4(v.mean()), "sd": r4(v.std()), "min": r4(v.min()), "max": r4(v.max())}


def react_both(model: Path, synthetic: Path, synthetic_aam: Path, conf: Path | None = None,
               who: str = "bench_emotion_seeds", real_aam: Path | None = None
               ) -> tuple[dict, dict]:
    """``emoreact react`` of the real test video (the shipped real-face AAM, or ``real_aam``)
    and of the synthetic video (``--aam synthetic_aam``), each with ``--model model``: (real,
    synthetic) summaries."""
    out = []
    real_extra = ("--aam", str(real_aam)) if real_aam is not None else ()
    for video, extra, keys in (
            (VIDEO, real_extra, ("trusted_of_face_frames", "smoothed_level_mean", "smoothed_level_sd",
                         "gestures", "gesture_kinds")),
            (synthetic, ("--aam", str(synthetic_aam)),
             ("mae_vs_truth", "trusted_of_face_frames", "gestures", "gesture_kinds"))):
        info, h5, tmp = run_react(video, conf, (*extra, "--model", str(model)))
        if h5 is None:
            raise SystemExit(f"{who}: react of {video.name} with {model.name} failed: "
                             f"{info.get('error')}")
        s = reaction_summary(h5, info["wall_s"], None)
        shutil.rmtree(tmp, ignore_errors=True)
        out.append({key: s.get(key) for key in keys})
    return out[0], out[1]


def video_spreads(rows: list[dict]) -> dict:
    """Spreads over seeds of :func:`react_both`'s figures, ``rows`` each holding ``real_video``
    and ``synthetic_video``."""
    kinds = [r["real_video"]["gesture_kinds"] for r in rows]
    return {
        "real_video_gestures": spread([r["real_video"]["gestures"] for r in rows]),
        "real_video_sad_gestures": spread([k.count("sad") for k in kinds]),
        "real_video_happy_gestures": spread([k.count("happy") for k in kinds]),
        "real_video_level_mean": spread([r["real_video"]["smoothed_level_mean"] for r in rows]),
        "real_video_level_sd": spread([r["real_video"]["smoothed_level_sd"] for r in rows]),
        "real_video_trusted": spread([r["real_video"]["trusted_of_face_frames"] for r in rows]),
        "synthetic_video_mae": spread([r["synthetic_video"]["mae_vs_truth"] for r in rows]),
        "synthetic_video_gestures": spread([r["synthetic_video"]["gestures"] for r in rows]),
    }


def write_report(report: dict, path: Path, t0: float) -> None:
    """Add the run's seconds, write the JSON to ``path`` and print it."""
    report["seconds"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(report, indent=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n")
    print(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=6, help="train seeds 0..N-1 (default 6)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a config key for the data, the features and the training "
                         "(TOML value), e.g. prepare.speech_max=0.2; repeatable")
    ap.add_argument("--aam", type=Path, default=None,
                    help="react to the real video with this landmark model (default: shipped)")
    ap.add_argument("--json", type=Path, default=RESULTS / "bench_emotion_seeds.json")
    args = ap.parse_args()
    if args.aam is not None and not args.aam.is_file():
        ap.error(f"--aam {args.aam}: no such file")
    if args.seeds < 1:
        raise SystemExit("bench_emotion_seeds: --seeds must be at least 1")
    if not VIDEO.exists():
        raise SystemExit(f"bench_emotion_seeds: {VIDEO} not found (the real test video)")
    t0 = time.perf_counter()
    try:
        cfg = parse_sets(args.set)
    except ValueError as exc:
        ap.error(str(exc))
    work = Path(tempfile.mkdtemp(prefix="bench_emotion_seeds_"))
    report: dict = {"bench": "bench_emotion_seeds", "video": str(VIDEO), "seeds": args.seeds,
                    "overrides": cfg, "real_video_aam": str(args.aam) if args.aam else "shipped",
                    "per_seed": []}
    try:
        conf = write_config(work / "overlay.toml", cfg)
        data = work / "data"
        log("prepare, fit-aam, prepare video")
        emoreact(data, "prepare", config=conf)
        emoreact(data, "fit-aam", config=conf)
        synthetic = data / "synthetic_video.mp4"
        emoreact(data, "prepare", "video", str(synthetic), config=conf)
        for k in range(args.seeds):
            run = work / f"seed{k}"
            run.mkdir()
            os.symlink(data / "features.h5", run / "features.h5")
            emoreact(run, "train", config=conf, seed=k)
            # model.h5, or model_<method>.h5 for another [train] method: the one the run wrote
            made = sorted(run.glob("model*.h5"))
            if len(made) != 1:
                raise SystemExit(f"bench_emotion_seeds: train wrote {[m.name for m in made]}, "
                                 "expected one model file")
            model = made[0]
            import h5py

            with h5py.File(model, "r") as f:
                metrics = _attr(f.attrs["metrics"])
            row: dict = {"seed": k, "model": model.name, "held_out_mae": r4(metrics["test"]["mae"])}
            row["real_video"], row["synthetic_video"] = react_both(
                model, synthetic, data / "aam.h5", conf,
                real_aam=args.aam.resolve() if args.aam is not None else None)
            log(f"seed {k}: held-out MAE {row['held_out_mae']}, real video "
                f"{row['real_video']['gestures']} gestures {row['real_video']['gesture_kinds']}, "
                f"synthetic MAE {row['synthetic_video']['mae_vs_truth']}")
            report["per_seed"].append(row)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    rows = report["per_seed"]
    report["summary"] = {"held_out_mae": spread([r["held_out_mae"] for r in rows]),
                         **video_spreads(rows)}
    write_report(report, args.json, t0)

if __name__ == "__main__":
    main()
