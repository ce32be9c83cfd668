"""The per-level trajectory library (``trajectories.h5``, schema ``emoreact.trajectories`` v1) and
its CSV / ROS ``trajectory_msgs/JointTrajectory`` exports."""

from __future__ import annotations

import csv
import json
import math
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..artefacts import read_artefact
from ..errors import ArtefactError, ConfigError, InputError
from ._gesture import GesturePlan, Trajectory, gesture_for_level, level_grid, rest_trajectory
from ._robot import Limits, load_robot
from ._verify import CHECKS, fastest_duration, verify_trajectory

__all__ = [
    "SCHEMA",
    "TrajectoryLibrary",
    "build_trajectories",
    "export_csv",
    "export_ros",
    "library_arrays",
    "load_library",
    "trajectory_for_level",
]

SCHEMA = "emoreact.trajectories"
SCHEMA_VERSION = 1


def trajectory_for_level(model: pin.Model, limits: Limits, plans: dict[str, GesturePlan],
                         level: float, cfg: dict, *, retime: bool | None = None) -> Trajectory:
    """The verified reaction trajectory for any level in [1, 5].

    Parameters
    ----------
    model, limits
        The robot (``load_robot``, ``joint_limits``; scale ``limits`` by the config's
        ``torque_scale``/``velocity_scale`` before calling).
    plans : dict
        ``{"happy": GesturePlan, "sad": GesturePlan}``.
    level : float
    cfg : dict
        The ``[trajectory]`` section.
    retime : bool, optional
        Override ``cfg["retime"]``: on a violation, slow the gesture down to the fastest duration
        that passes (``trajectory.nominal_duration`` keeps the law's value) instead of raising.

    Raises
    ------
    LimitViolation
        The trajectory breaks a limit and retiming is off (or cannot fix it).
    """
    retime = bool(cfg["retime"]) if retime is None else retime
    kind, duration = gesture_for_level(level, cfg)
    rate = float(cfg["rate_hz"])
    margin = float(cfg["position_margin_deg"])
    threads = int(cfg["threads"])
    if kind is None:
        tr = rest_trajectory(model, cfg, level)
    else:
        if kind not in plans:
            raise ArtefactError(f"no {kind!r} gesture in the trajectory library")
        tr = plans[kind].sample(duration, rate, level)
    tr.nominal_duration = tr.duration
    rep = verify_trajectory(model, limits, tr, position_margin_deg=margin, threads=threads,
                            raise_on_violation=not retime or kind is None)
    if rep.ok or kind is None:
        return tr
    new_T, tr2 = fastest_duration(model, limits, plans[kind], rate, start=duration,
                                  position_margin_deg=margin, tol=float(cfg["retime_tol_s"]),
                                  max_duration=float(cfg["retime_max_s"]), threads=threads,
                                  level=level)
    tr2.nominal_duration = duration
    return tr2


def build_trajectories(model: pin.Model, limits: Limits, plans: dict[str, GesturePlan], cfg: dict,
                       levels: Iterable[float] | None = None,
                       progress: Callable[[Iterable], Iterable] | None = None
                       ) -> list[Trajectory]:
    """Verified trajectories for every level of the grid (``level_min:level_step:level_max``).

    Raises
    ------
    LimitViolation
        At the first failing level when ``cfg["retime"]`` is false.
    """
    levels = level_grid(cfg) if levels is None else np.asarray(list(levels), dtype=float)
    it = progress(levels) if progress else levels
    return [trajectory_for_level(model, limits, plans, float(lv), cfg) for lv in it]


def _level_key(level: float) -> str:
    return f"traj/{level:.3f}"


def library_arrays(trajs: list[Trajectory], limits: Limits, plans: dict[str, GesturePlan]
                   ) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Arrays and units for ``write_artefact`` (layout in the module docstring of the CLI)."""
    L, nv = len(trajs), len(limits.names)
    arrays: dict[str, np.ndarray] = {
        "joint_names": np.array(limits.names),
        "levels": np.array([t.level for t in trajs]),
        "kind": np.array([t.kind for t in trajs]),
        "duration": np.array([t.duration for t in trajs]),
        "nominal_duration": np.array([t.nominal_duration for t in trajs]),
        "retimed": np.array([abs(t.duration - t.nominal_duration) > 1e-12 for t in trajs]),
        "ok": np.array([bool(t.report.ok) for t in trajs]),
        "n_samples": np.array([len(t.t) for t in trajs], dtype=np.int32),
        "peak_torque": np.stack([t.report.peak_torque for t in trajs]),
        "rms_torque": np.stack([t.report.rms_torque for t in trajs]),
        "peak_velocity": np.stack([t.report.peak_velocity for t in trajs]),
        "limits/lower": limits.lower, "limits/upper": limits.upper,
        "limits/velocity": limits.velocity, "limits/torque_peak": limits.torque_peak,
        "limits/torque_avg": limits.torque_avg,
    }
    units = {"levels": "1", "duration": "s", "nominal_duration": "s", "peak_torque": "N m",
             "rms_torque": "N m", "peak_velocity": "rad/s", "limits/lower": "rad",
             "limits/upper": "rad", "limits/velocity": "rad/s", "limits/torque_peak": "N m",
             "limits/torque_avg": "N m"}
    for check in CHECKS:
        arrays[f"margins/{check}"] = np.stack([t.report.margins[check] for t in trajs])
        units[f"margins/{check}"] = {"position": "rad", "velocity": "rad/s"}.get(check, "N m")
    for t in trajs:
        k = _level_key(t.level)
        for name, unit in (("t", "s"), ("q", "rad"), ("qd", "rad/s"), ("qdd", "rad/s^2"),
                           ("tau", "N m")):
            arrays[f"{k}/{name}"] = getattr(t, name)
            units[f"{k}/{name}"] = unit
    for kind, plan in plans.items():
        arrays[f"plans/{kind}/s"] = plan.s
        arrays[f"plans/{kind}/q"] = plan.q
        units[f"plans/{kind}/q"] = "rad"
    assert arrays["peak_torque"].shape == (L, nv)
    return arrays, units


@dataclass
class TrajectoryLibrary:
    """``trajectories.h5`` in memory.

    Attributes
    ----------
    path : Path
    levels, duration, nominal_duration : ndarray (L,)
    kind : ndarray (L,) of str
    ok, retimed : ndarray (L,) of bool
    joint_names : list of str
    limits : Limits
        The (possibly scaled) limits the library was verified against.
    plans : dict of str to GesturePlan
    cfg : dict
        The ``[trajectory]`` section it was built with.
    """

    path: Path
    levels: np.ndarray
    kind: np.ndarray
    duration: np.ndarray
    nominal_duration: np.ndarray
    ok: np.ndarray
    retimed: np.ndarray
    joint_names: list[str]
    limits: Limits
    plans: dict[str, GesturePlan]
    cfg: dict
    _arrays: dict[str, np.ndarray]

    def index(self, level: float) -> int:
        """Index of the stored level nearest ``level``."""
        if not math.isfinite(level) or not 1.0 <= level <= 5.0:
            raise InputError(f"emotion level must be a number in [1, 5], got {level}")
        return int(np.argmin(np.abs(self.levels - level)))

    def stored(self, level: float) -> Trajectory:
        """The stored trajectory of the grid level nearest ``level`` (t, q, q̇, q̈, τ)."""
        i = self.index(level)
        k = _level_key(float(self.levels[i]))
        a = self._arrays
        return Trajectory(kind=str(self.kind[i]), level=float(self.levels[i]),
                          duration=float(self.duration[i]), t=a[f"{k}/t"], q=a[f"{k}/q"],
                          qd=a[f"{k}/qd"], qdd=a[f"{k}/qdd"], tau=a[f"{k}/tau"],
                          nominal_duration=float(self.nominal_duration[i]))

    def at_level(self, level: float, *, model: pin.Model | None = None,
                 retime: bool | None = None) -> Trajectory:
        """A trajectory for exactly ``level`` (off the grid too), rebuilt from the stored via
        points with the stored config and re-verified against the stored limits."""
        model = load_robot(self.cfg.get("urdf") or None, float(self.cfg["armature"])) \
            if model is None else model
        return trajectory_for_level(model, self.limits, self.plans, float(level), self.cfg,
                                    retime=retime)


def load_library(path: str | Path) -> TrajectoryLibrary:
    """Read ``trajectories.h5`` (checks schema ``emoreact.trajectories`` v1)."""
    art = read_artefact(path, SCHEMA, SCHEMA_VERSION)
    try:
        cfg = tomllib.loads(art.config)["trajectory"]
    except (tomllib.TOMLDecodeError, KeyError):
        raise ArtefactError(f"{art.path}: no [trajectory] config stored") from None
    names = [str(n) for n in art["joint_names"]]
    lim = Limits(names, art["limits/lower"], art["limits/upper"], art["limits/velocity"],
                 art["limits/torque_peak"], art["limits/torque_avg"])
    plans = {}
    for kind in ("happy", "sad"):
        if f"plans/{kind}/s" in art:
            plans[kind] = GesturePlan(kind, art[f"plans/{kind}/s"], art[f"plans/{kind}/q"])
    return TrajectoryLibrary(path=art.path, levels=art["levels"], kind=art["kind"],
                             duration=art["duration"], nominal_duration=art["nominal_duration"],
                             ok=art["ok"], retimed=art["retimed"], joint_names=names, limits=lim,
                             plans=plans, cfg=cfg, _arrays=art.arrays)


# ------------------------------------------------------------------------------------- exports


def export_csv(traj: Trajectory, names: list[str], path: str | Path) -> Path:
    """One row per sample: ``t``, then ``q_<joint>``, ``qd_<joint>``, ``qdd_<joint>``,
    ``tau_<joint>`` for every joint (rad, rad/s, rad/s², N m)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    cols = ["t"] + [f"{pre}_{n}" for pre in ("q", "qd", "qdd", "tau") for n in names]
    tau = traj.tau if traj.tau is not None else np.full_like(traj.q, np.nan)
    block = np.column_stack([traj.t, traj.q, traj.qd, traj.qdd, tau])
    tmp = p.with_name(p.name + ".partial")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows([[f"{v:.9g}" for v in row] for row in block])
    tmp.replace(p)
    return p


def ros_message(traj: Trajectory, names: list[str], frame_id: str = "torso") -> dict:
    """A ``trajectory_msgs/JointTrajectory``-shaped dict (header, joint_names, points with
    positions, velocities, accelerations, effort, time_from_start {secs, nsecs})."""
    points = []
    tau = traj.tau
    for i, ti in enumerate(traj.t):
        secs = int(math.floor(ti + 1e-12))
        nsecs = int(round((ti - secs) * 1e9))
        if nsecs >= 1_000_000_000:
            secs, nsecs = secs + 1, nsecs - 1_000_000_000
        pt = {"positions": [float(x) for x in traj.q[i]],
              "velocities": [float(x) for x in traj.qd[i]],
              "accelerations": [float(x) for x in traj.qdd[i]],
              "effort": [] if tau is None else [float(x) for x in tau[i]],
              "time_from_start": {"secs": secs, "nsecs": nsecs}}
        points.append(pt)
    return {"header": {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": frame_id},
            "joint_names": list(names), "points": points}


def _yaml_list(xs: list[float]) -> str:
    return "[" + ", ".join(f"{x:.9g}" for x in xs) + "]"


def export_ros(traj: Trajectory, names: list[str], path: str | Path) -> Path:
    """Write :func:`ros_message` as JSON (``.json``) or YAML (``.yaml``/``.yml``, block style with
    flow lists, as ``rostopic echo`` prints it)."""
    p = Path(path)
    msg = ros_message(traj, names)
    suffix = p.suffix.lower()
    if suffix == ".json":
        text = json.dumps(msg, indent=1)
    elif suffix in (".yaml", ".yml"):
        lines = ["header:", "  seq: 0", "  stamp:", "    secs: 0", "    nsecs: 0",
                 f"  frame_id: \"{msg['header']['frame_id']}\"",
                 "joint_names: [" + ", ".join(f"\"{n}\"" for n in names) + "]", "points:"]
        for pt in msg["points"]:
            lines += [f"  - positions: {_yaml_list(pt['positions'])}",
                      f"    velocities: {_yaml_list(pt['velocities'])}",
                      f"    accelerations: {_yaml_list(pt['accelerations'])}",
                      f"    effort: {_yaml_list(pt['effort'])}",
                      "    time_from_start:",
                      f"      secs: {pt['time_from_start']['secs']}",
                      f"      nsecs: {pt['time_from_start']['nsecs']}"]
        text = "\n".join(lines) + "\n"
    else:
        raise ConfigError(f"{p}: ROS export needs a .yaml, .yml or .json file name")
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".partial")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(p)
    return p
