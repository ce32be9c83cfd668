"""Input-novelty score (max |z| of the network's standardised inputs) on the model's own rows.

Usage: ``python bench/bench_react_novelty.py OUT`` with ``OUT`` holding ``features.h5`` and
``model.h5`` (``emoreact prepare / fit-aam / train``). Prints JSON: percentiles of the score per
split and the fraction of rows each candidate ``[react] max_novelty`` would gate — the
measurement behind its default (a gate that keeps >= 99.5 % of the held-out rows).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from emoreact.pipeline.emotion import load_emotion_model, load_features
from emoreact.pipeline.emotion._model import _relative
from emoreact.pipeline.react import novelty_score


def main(out: Path) -> dict:
    model = load_emotion_model(out / "model.h5")
    splits = load_features(out / "features.h5")
    rel = _relative(splits, model.baseline)  # the baseline-relative rows train() standardised
    res: dict = {"baseline": model.baseline}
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
    print(json.dumps(main(Path(sys.argv[1] if len(sys.argv) > 1 else "out")), indent=1))
