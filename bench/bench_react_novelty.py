"""Input-novelty score (max |z| of the network's standardised inputs) on the model's own rows.

Usage: ``python bench/bench_react_novelty.py [--out OUT]`` with ``OUT`` (default ``outputs``)
holding ``features.h5`` and ``model.h5`` (``emoreact prepare / fit-aam / train``; ``make
reproduce`` makes them). Prints JSON: percentiles of the score per split and the fraction of rows
each candidate ``[react] max_novelty`` would gate — the measurement behind its default (a gate
that keeps >= 99.5 % of the held-out rows). It has no peer, so it prints no ratio.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from emoreact.pipeline.emotion import baseline_relative, load_emotion_model, load_features
from emoreact.pipeline.react import novelty_score
from emoreact.pipeline.registry import ARTEFACTS


def main(out: Path) -> dict:
    model_path, features_path = ARTEFACTS["model"].path(out), ARTEFACTS["features"].path(out)
    missing = [p.name for p in (model_path, features_path) if not p.is_file()]
    if missing:
        return {"bench": "react_novelty", "skipped": f"{', '.join(missing)} missing under {out} "
                                                     "(run make reproduce first)"}
    model = load_emotion_model(model_path)
    splits = load_features(features_path)
    rel = baseline_relative(splits, model.baseline)  # the rows train() standardised
    res: dict = {"bench": "react_novelty", "baseline": model.baseline}
    for name in ("train", "val", "test"):
        if not splits.n(name):
            continue
        z = (rel[name] - model.x_mean) / model.x_std
        s = novelty_score(z)
        res[name] = {"n": int(s.size),
                     **{f"p{q}": float(np.percentile(s, q)) for q in (50, 90, 99, 99.5, 100)},
                     **{f"gated_at_{g}": float(np.mean(s > g)) for g in (3.0, 4.0, 5.0, 6.0)}}
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the run's output folder")
    print(json.dumps(main(ap.parse_args().out), indent=1))
