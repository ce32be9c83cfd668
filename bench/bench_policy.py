"""Approach/avoid policy: Q-learning's training time to 0.99 of the optimum (JSON on stdout).

Measured in one run, on the default ``[policy]`` grid (seed 003 §7.3):

- emoreact's Q-learning (:func:`emoreact.pipeline.policy.train_policy`): training seconds until
  the greedy policy first reaches ``target_ratio`` (0.99) of the optimal return on the test
  episodes (checkpoints every 1,000 episodes, off the clock), the final ratio, steps per second;
- a reference loop, written the way a tutorial writes tabular Q-learning: a numpy Q-table
  (``np.argmax``/``np.max`` on its rows) and an environment that computes the distance and angle
  with ``math.hypot``/``math.atan2`` at every step, no gymnasium. It is the same algorithm (the
  same "empty" table) on the same MDP — its observations and rewards are checked against the
  stage's environment on every step of a warm-up — with its own random draws, so its steps per
  second and its time to the target are the peer;
- value iteration (:func:`value_iteration`), which needs the model Q-learning does without: its
  seconds to the exact optimum;
- the default trained with seeds 0..4 (``--seeds``): how often it ends at or above the target
  and how long it takes to first reach it;
- with ``--variants``, the final ratio under the other readings of the thesis (``angle_frame``
  grid / literal, ``distance_code`` exact, ``q_init`` zero, a random start cell).

``ratio_*`` > 1 means emoreact is faster (time) or better.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from emoreact.pipeline.policy import (ApproachAvoidEnv, PolicySettings,  # noqa: E402
                                      epsilon_schedule, train_policy, value_iteration)
from emoreact.pipeline.streams import stream  # noqa: E402

DIRS = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))


class ReferenceEnv:
    """The grid as a tutorial writes it: positions as tuples, geometry recomputed every step."""

    def __init__(self, s: PolicySettings, rng: np.random.Generator):
        self.s, self.rng, self.g = s, rng, int(s.grid_size)
        c, r = self.g // 2, int(s.negative_region)
        self.negs = [(x, y) for x in range(c - r, c + r + 1) for y in range(c - r, c + r + 1)]
        # the rounded distance codes in the stage's order (np.unique of the rounded distances)
        ds = sorted({int(math.floor(math.hypot(dx, dy) + 0.5)) for dx in range(self.g)
                     for dy in range(self.g)})
        self.dcode = {d: i for i, d in enumerate(ds)}

    def angle(self, dx: int, dy: int, h: int) -> int:
        rel = round(math.degrees(math.atan2(dy, dx)) / 45.0, 9) - h
        return int(math.floor(rel + 0.5)) % 8

    def obs(self) -> int:
        (ax, ay), (px, py), h = self.agent, self.pos, self.h
        d = self.dcode[int(math.floor(math.hypot(px - ax, py - ay) + 0.5))]
        o = (d * 8 + self.angle(px - ax, py - ay, h)) * 18
        nx, ny = self.neg[0] - ax, self.neg[1] - ay
        cheb = max(abs(nx), abs(ny))
        if cheb == 0:
            o += 9 + 8
        elif cheb <= self.s.negative_sight:
            o += 9 + self.angle(nx, ny, h)
        return o

    def reset(self) -> int:
        g = self.g
        self.neg = self.negs[int(self.rng.integers(len(self.negs)))]
        self.agent = tuple(self.s.agent_start)
        free = [(x, y) for x in range(g) for y in range(g) if (x, y) not in (self.neg, self.agent)]
        self.pos = free[int(self.rng.integers(len(free)))]
        self.h = int(self.rng.integers(8))
        self.t = 0
        return self.obs()

    def step(self, k: int):
        h = (self.h + k) % 8
        x, y = self.agent[0] + DIRS[h][0], self.agent[1] + DIRS[h][1]
        old = self.agent
        if 0 <= x < self.g and 0 <= y < self.g:
            self.agent = (x, y)
        self.h = h
        px, py = self.pos
        done = self.agent == self.pos
        if done:
            r = 0.0
        else:
            before = math.hypot(px - old[0], py - old[1])
            after = math.hypot(px - self.agent[0], py - self.agent[1])
            r = -self.s.punish_toward if after < before else -self.s.punish_away
        if max(abs(self.agent[0] - self.neg[0]), abs(self.agent[1] - self.neg[1])) <= \
                self.s.negative_radius:
            r -= self.s.punish_negative
        self.t += 1
        return self.obs(), r, done, self.t >= self.s.max_steps


def reference_q_learning(s: PolicySettings, seed: int, solution, configs, every: int):
    """Tabular Q-learning with numpy rows and the stage's "empty" table (-inf = not tried: the
    first update stores the target, an empty state bootstraps 0), checkpoints like the stage's."""
    rng = np.random.default_rng([seed, 99])
    env = ReferenceEnv(s, rng)
    q = np.full((solution.mdp.observations().max() + 1, 8), -np.inf)
    eps = epsilon_schedule(s)
    clock, steps, first = 0.0, 0, None
    curve = []
    for lo in range(0, len(eps), every):
        t0 = time.perf_counter()
        for e in eps[lo:lo + every]:
            obs, done = env.reset(), False
            while not done:
                a = int(rng.integers(8)) if rng.random() < e else int(np.argmax(q[obs]))
                nobs, r, term, trunc = env.step(a)
                future = 0.0 if term else np.max(q[nobs])
                target = r + s.gamma * (0.0 if future == -np.inf else future)
                if q[obs, a] == -np.inf:
                    q[obs, a] = target
                else:
                    q[obs, a] += s.alpha * (target - q[obs, a])
                obs, done, steps = nobs, term or trunc, steps + 1
        clock += time.perf_counter() - t0
        ratio = solution.compare(q, configs)["return_ratio"]
        curve.append((lo + every, clock, ratio))
        if first is None and ratio >= s.target_ratio:
            first = (lo + every, clock)
    return {"train_seconds": clock, "steps": steps, "steps_per_s": steps / clock,
            "final_return_ratio": curve[-1][2],
            "target_episode": first[0] if first else -1,
            "target_seconds": first[1] if first else None,
            "curve": [[int(e), round(t, 3), round(r, 4)] for e, t, r in curve]}


def check_reference(s: PolicySettings) -> int:
    """Drive the reference and the stage's environment through the same configurations and
    actions; return how many steps were compared (raises on any disagreement)."""
    rng = np.random.default_rng(5)
    env = ApproachAvoidEnv(s)
    ref = ReferenceEnv(s, np.random.default_rng(0))
    n = 0
    for _ in range(300):
        ref.reset()
        obs, _ = env.reset(options={"agent": ref.agent, "heading": ref.h, "positive": ref.pos,
                                    "negative": ref.neg})
        assert obs == ref.obs(), "reference observation differs"
        for _ in range(20):
            k = int(rng.integers(8))
            o1, r1, t1, _, _ = env.step(k)
            o2, r2, t2, _ = ref.step(k)
            assert (o1, r1, t1) == (o2, r2, t2), \
                f"reference step differs: {(o1, r1, t1)} vs {(o2, r2, t2)}"
            n += 1
            if t1:
                break
    return n


def ours(s: PolicySettings, seed: int) -> dict:
    r = train_policy(settings=s, rng=stream(seed, "policy.train"))
    steps = int(r.steps[:s.n_train].sum())
    return {"train_seconds": r.train_seconds, "steps": steps,
            "steps_per_s": steps / r.train_seconds,
            "final_return_ratio": r.metrics["return_ratio"],
            "optimal_action_fraction": r.metrics["optimal_action_fraction"],
            "reached": r.metrics["reached"], "negative_hits": r.metrics["negative_hits"],
            "target_episode": r.target_episode,
            "target_seconds": None if r.target_episode < 0 else r.target_seconds,
            "value_iteration_seconds": r.solution.seconds,
            "value_iteration_sweeps": r.solution.sweeps}, r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=int, default=1000, help="checkpoint every N episodes")
    ap.add_argument("--variants", action=argparse.BooleanOptionalAction, default=True,
                    help="also train under the other readings of the thesis")
    ap.add_argument("--seeds", type=int, default=5,
                    help="also train the default with seeds 0..N-1 (robustness; 0 = no)")
    args = ap.parse_args()
    s = PolicySettings(eval_every=args.every)
    compared = check_reference(s)
    mine, result = ours(s, args.seed)
    t0 = time.perf_counter()
    solution = value_iteration(ApproachAvoidEnv(s).geometry)
    vi_s = time.perf_counter() - t0
    ref = reference_q_learning(s, args.seed, result.solution, result.test_configs, args.every)
    out = {"settings": s.training_config(), "reference_steps_checked": compared,
           "emoreact": mine, "reference_numpy_loop": ref,
           "value_iteration": {"seconds": vi_s, "sweeps": solution.sweeps},
           "ratio_steps_per_s_vs_numpy_loop": mine["steps_per_s"] / ref["steps_per_s"]}
    if mine["target_seconds"] and ref["target_seconds"]:
        out["ratio_time_to_target_numpy_loop_over_emoreact"] = (ref["target_seconds"]
                                                                / mine["target_seconds"])
    if mine["target_seconds"]:
        out["ratio_value_iteration_s_over_time_to_target"] = vi_s / mine["target_seconds"]
    if args.seeds:
        runs = [mine if sd == args.seed else ours(s, sd)[0] for sd in range(args.seeds)]
        final = [r["final_return_ratio"] for r in runs]
        hit = [r["target_seconds"] for r in runs if r["target_seconds"] is not None]
        out["seeds"] = {"n": args.seeds, "final_return_ratio": final,
                        "final_at_least_target": sum(f >= s.target_ratio for f in final),
                        "reached_target": len(hit),
                        "target_seconds": [r["target_seconds"] for r in runs],
                        "target_episode": [r["target_episode"] for r in runs],
                        "median_target_seconds": float(np.median(hit)) if hit else None}
    if args.variants:
        out["variants"] = {}
        for name, kw in {"angle_frame=grid": {"angle_frame": "grid"},
                         "angle_frame=literal": {"angle_frame": "literal"},
                         "distance_code=exact": {"distance_code": "exact"},
                         "q_init=zero": {"q_init": "zero"},
                         "agent_start=[] (random)": {"agent_start": []},
                         "negative_radius=1": {"negative_radius": 1}}.items():
            v, _ = ours(s.replace(**kw), args.seed)
            out["variants"][name] = {k: v[k] for k in ("final_return_ratio",
                                                       "optimal_action_fraction", "reached",
                                                       "negative_hits", "target_seconds",
                                                       "train_seconds")}
    print(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
