"""Verification throughput of emoreact's HOAP-3 trajectory check vs Pinocchio's own batch RNEA.

Work: every trajectory of the default library (levels 1.0..5.0 step 0.1, 200 Hz). emoreact's
``verify_trajectory`` (RNEA torques with gravity + range, velocity, peak and RMS torque checks,
one call per trajectory) is timed against ``pinocchio.rneaInParallel`` with one thread on the same
samples in one batch (torques only, no checks) and against a Python loop of ``pin.rnea``.

Optional (``--toppra``): the retiming of a 1-s happy gesture by bisection vs toppra's minimum
time (Interpolation discretisation) in ``bench/.peers/toppra`` (a venv created here, sharing the
main venv's packages through a .pth file; toppra is never a dependency of emoreact).

Prints one JSON object; ``ratio_rneaInParallel_over_emoreact`` is the goal metric (<= 2 is
"within 2x of rneaInParallel": emoreact's throughput at least half of Pinocchio's).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from emoreact.pipeline import hoap3 as h  # noqa: E402
from emoreact.pipeline.streams import stream  # noqa: E402

HERE = Path(__file__).resolve().parent


def best_of(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def library(settings: h.TrajectorySettings) -> h.LibraryBuild:
    """The default library, built as ``emoreact trajectory build`` builds it (seed 0)."""
    return h.build_trajectory_library(settings=settings,
                                      rng=stream(0, "trajectory.demonstrations"))


def toppra_peer(plan, limits, robot) -> dict:
    """Minimum time of the same gesture by toppra, run in the peers venv."""
    venv = HERE / ".peers" / "toppra"
    py = venv / "bin" / "python"
    if not (venv / ".ready").exists():
        if not py.exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        site = subprocess.run([str(py), "-c", "import site; print(site.getsitepackages()[0])"],
                              check=True, capture_output=True, text=True).stdout.strip()
        main_site = [p for p in sys.path if p.endswith("site-packages")][0]
        # addsitedir also runs the main venv's .pth files (Pinocchio's cmeel prefix needs them)
        Path(site, "_emoreact_main.pth").write_text(
            f"import site; site.addsitedir({main_site!r})\n")
        subprocess.run([str(py), "-m", "pip", "install", "-q", "toppra==0.6.*"], check=True)
        (venv / ".ready").write_text("ok\n")
    payload = {"s": plan.s.tolist(), "q": plan.q.tolist(), "vmax": limits.velocity.tolist(),
               "tmax": limits.torque_peak.tolist(), "urdf": str(robot.urdf)}
    code = r'''
import json, sys, time
import numpy as np, pinocchio as pin, toppra as ta, toppra.constraint as constraint, toppra.algorithm as algo
from scipy.interpolate import CubicSpline
p = json.loads(sys.stdin.read())
model = pin.buildModelFromUrdf(p["urdf"]); data = model.createData()
s, q = np.array(p["s"]), np.array(p["q"])
path = ta.SplineInterpolator(s, q, bc_type="clamped")
vmax, tmax = np.array(p["vmax"]), np.array(p["tmax"])
pc_vel = constraint.JointVelocityConstraint(np.stack([-vmax, vmax], 1))
def inv_dyn(q, v, a):
    return pin.rnea(model, data, q, v, a)
pc_trq = constraint.JointTorqueConstraint(inv_dyn, np.stack([-tmax, tmax], 1), np.zeros(model.nv),
    discretization_scheme=constraint.DiscretizationType.Interpolation)
t0 = time.perf_counter()
inst = algo.TOPPRA([pc_vel, pc_trq], path, gridpoints=np.linspace(0, 1, 401), parametrizer="ParametrizeConstAccel")
jnt = inst.compute_trajectory(0, 0)
dt = time.perf_counter() - t0
print(json.dumps({"toppra_min_time_s": float(jnt.duration), "toppra_seconds": dt}))
'''
    r = subprocess.run([str(py), "-c", code], input=json.dumps(payload), capture_output=True,
                       text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--toppra", action="store_true", help="also compare retiming with toppra")
    args = ap.parse_args()
    settings = h.TrajectorySettings()
    build = library(settings)
    robot, limits, plans, trajs = build.robot, build.limits, build.plans, build.trajectories
    model = robot.model
    n = sum(len(t.t) for t in trajs)
    Q = np.concatenate([t.q for t in trajs])
    V = np.concatenate([t.qd for t in trajs])
    A = np.concatenate([t.qdd for t in trajs])

    def emoreact_verify():
        for t in trajs:
            h.verify_trajectory(robot, limits, t)

    pool = pin.ModelPool(model, 1)
    Qf, Vf, Af = (np.asfortranarray(x.T) for x in (Q, V, A))
    tau = np.empty((model.nv, n), order="F")

    def pin_parallel():
        pin.rneaInParallel(1, pool, Qf, Vf, Af, tau)

    data = model.createData()

    def pin_loop():
        for i in range(n):
            pin.rnea(model, data, Q[i], V[i], A[i])

    # Interleaved best-of: the machine is shared, so each repeat times all three back to back.
    t_ours = t_par = t_loop = float("inf")
    for r in range(args.repeat):
        t_ours = min(t_ours, best_of(emoreact_verify, 1))
        t_par = min(t_par, best_of(pin_parallel, 1))
        if r % 2 == 0:
            t_loop = min(t_loop, best_of(pin_loop, 1))
    # same torques
    ours = np.concatenate([t.tau for t in trajs])
    assert np.allclose(ours, tau.T, atol=1e-12)
    res = {
        "bench": "hoap3_verification",
        "samples": n, "trajectories": len(trajs), "nv": model.nv,
        "emoreact_verify_samples_per_s": n / t_ours,
        "rneaInParallel_1thread_samples_per_s": n / t_par,
        "pin_rnea_python_loop_samples_per_s": n / t_loop,
        "ratio_rneaInParallel_over_emoreact": t_ours / t_par,
        "ratio_emoreact_over_pin_rnea_loop": t_loop / t_ours,
        "goal_within_2x": bool(t_ours / t_par <= 2.0),
        "pinocchio": pin.__version__,
        "repeat": args.repeat,
    }
    # retiming example: the happy gesture asked to play in 1 s
    t0 = time.perf_counter()
    T, tr = h.fastest_duration(robot, limits, plans["happy"], float(settings.rate_hz), start=1.0,
                               tol=float(settings.retime_tol_s))
    res["retime_happy_from_1s"] = {"bisection_min_time_s": T,
                                   "bisection_seconds": time.perf_counter() - t0,
                                   "binding": [v for v in h.verify_trajectory(
                                       robot, limits, plans["happy"].sample(0.98 * T, 200.0)
                                   ).violations][:2]}
    if args.toppra:
        try:
            res["retime_happy_from_1s"].update(toppra_peer(plans["happy"], limits, robot))
        except (subprocess.CalledProcessError, OSError) as exc:
            res["retime_happy_from_1s"]["toppra_error"] = str(exc)[:300]
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
