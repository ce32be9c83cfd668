"""Trajectory verification against joint, velocity and torque limits (seed §6.D), and retiming."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, LimitViolation
from ._gesture import GesturePlan, Trajectory
from ._robot import Limits, Robot, inverse_dynamics

__all__ = ["VerificationReport", "fastest_duration", "verify_trajectory"]

CHECKS = ("position", "velocity", "torque_peak", "torque_rms")


@dataclass
class VerificationReport:
    """Per-joint margins (positive = inside the limit) and the verdict.

    Attributes
    ----------
    ok : bool
    margins : dict of str to ndarray (nv,)
        ``position`` (rad, to the range shrunk by the position margin), ``velocity`` (rad/s),
        ``torque_peak`` and ``torque_rms`` (N m).
    peak_torque, rms_torque, peak_velocity : ndarray (nv,)
    violations : list of str
        One human-readable line per broken (check, joint).
    """

    ok: bool
    margins: dict[str, np.ndarray]
    peak_torque: np.ndarray
    rms_torque: np.ndarray
    peak_velocity: np.ndarray
    violations: list[str] = field(default_factory=list)

    @property
    def worst(self) -> str:
        return self.violations[0] if self.violations else "ok"


def verify_trajectory(robot: Robot, limits: Limits, traj: Trajectory, *,
                      position_margin_deg: float = 1.0, threads: int = 1,
                      raise_on_violation: bool = False) -> VerificationReport:
    """Check a trajectory and store its torques in ``traj.tau``.

    Positions must stay ``position_margin_deg`` inside the ranges; |q̇| under the velocity limit
    (an estimate for HOAP-3); torques from RNEA with gravity (Equ. 23-30): peak |τ| under the peak
    rating and the RMS over the gesture under the average rating, per joint.

    Parameters
    ----------
    robot : Robot
    limits : Limits
    traj : Trajectory
    position_margin_deg : float
    threads : int
        ``rneaInParallel`` threads.
    raise_on_violation : bool
        Raise :class:`LimitViolation` (naming the joint, check and values) instead of returning a
        failed report.

    Returns
    -------
    VerificationReport
    """
    q, qd, qdd = traj.q, traj.qd, traj.qdd
    if not (np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(qdd).all()):
        raise LimitViolation(f"{traj.kind} trajectory at level {traj.level:g}: non-finite samples")
    tau = inverse_dynamics(robot, q, qd, qdd, threads=threads)
    traj.tau = tau
    marg = math.radians(position_margin_deg)
    pos_m = np.minimum(q.min(axis=0) - (limits.lower + marg), (limits.upper - marg) - q.max(axis=0))
    peak_v = np.abs(qd).max(axis=0)
    peak_t = np.abs(tau).max(axis=0)
    rms_t = np.sqrt(np.mean(tau**2, axis=0))
    margins = {"position": pos_m, "velocity": limits.velocity - peak_v,
               "torque_peak": limits.torque_peak - peak_t, "torque_rms": limits.torque_avg - rms_t}
    values = {"position": None, "velocity": peak_v, "torque_peak": peak_t, "torque_rms": rms_t}
    caps = {"velocity": limits.velocity, "torque_peak": limits.torque_peak,
            "torque_rms": limits.torque_avg}
    units = {"position": "deg", "velocity": "rad/s", "torque_peak": "N m", "torque_rms": "N m"}
    violations = []
    for check in CHECKS:
        bad = np.flatnonzero(margins[check] < 0)
        for j in bad[np.argsort(margins[check][bad])]:
            name = limits.names[j]
            if check == "position":
                violations.append(f"joint {name} leaves its range (less {position_margin_deg:g}°) "
                                  f"by {math.degrees(-pos_m[j]):.2f} {units[check]}")
            else:
                violations.append(f"joint {name} {check.replace('_', ' ')} {values[check][j]:.3f} "
                                  f"{units[check]} > limit {caps[check][j]:.3f}")
    report = VerificationReport(ok=not violations, margins=margins, peak_torque=peak_t,
                                rms_torque=rms_t, peak_velocity=peak_v, violations=violations)
    traj.report = report
    if violations and raise_on_violation:
        more = f" (+{len(violations) - 1} more)" if len(violations) > 1 else ""
        raise LimitViolation(f"{traj.kind} gesture at level {traj.level:g} in {traj.duration:.2f} s: "
                             f"{violations[0]}{more}; use --retime to slow it down")
    return report


def fastest_duration(robot: Robot, limits: Limits, plan: GesturePlan, rate: float, *,
                     start: float, position_margin_deg: float = 1.0, tol: float = 0.01,
                     max_duration: float = 60.0, threads: int = 1, level: float = float("nan")
                     ) -> tuple[float, Trajectory]:
    """The shortest duration >= ``start`` whose trajectory passes, by bisection on the duration.

    Velocities scale as 1/T and the dynamic torques as 1/T², so the verdict is monotone in T
    except through gravity, which does not depend on T: when even ``max_duration`` fails (a
    position violation, or gravity alone above a rating) no retiming helps and
    :class:`LimitViolation` is raised.

    Parameters
    ----------
    robot : Robot
    limits : Limits
    plan : GesturePlan
    rate : float
        Sample rate, Hz.
    start : float
        The law's duration, s (the search never goes below it).
    position_margin_deg, threads
        As for :func:`verify_trajectory`.
    tol : float
        Bisection tolerance, s (> 0).
    max_duration : float
        Give up beyond this duration, s (> ``start``).
    level : float
        For the trajectory and the messages.

    Returns
    -------
    duration : float
        s, within ``tol`` of the fastest passing one.
    trajectory : Trajectory
        Sampled at that duration and verified (``.report.ok`` True).
    """
    if tol <= 0 or max_duration <= start:
        # a direct call's guard; TrajectorySettings checks retime_tol_s and retime_max_s
        raise ConfigError(f"retiming needs tol > 0 and max_duration > start, got tol {tol}, "
                          f"max_duration {max_duration}, start {start}")

    def run(T):
        tr = plan.sample(T, rate, level)
        rep = verify_trajectory(robot, limits, tr, position_margin_deg=position_margin_deg,
                                threads=threads)
        return rep.ok, tr

    ok, tr = run(start)
    if ok:
        return start, tr
    lo, hi = start, start
    best = None
    while hi < max_duration:  # bracket: double until it passes
        hi = min(2 * hi, max_duration)
        ok, tr = run(hi)
        if ok:
            best = (hi, tr)
            break
        lo = hi
    if best is None:
        at = "" if math.isnan(level) else f" at level {level:g}"
        raise LimitViolation(f"{plan.kind} gesture{at}: no duration up to {max_duration:g} s passes "
                             f"({tr.report.worst}); retiming cannot fix it")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        ok, tr = run(mid)
        if ok:
            hi, best = mid, (mid, tr)
        else:
            lo = mid
    return best
