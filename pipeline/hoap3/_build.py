"""The ``trajectory build`` stage: demonstrations to a verified per-level gesture library.

:func:`build_trajectory_library` runs the chain of the package docstring for every level of the
grid and returns a :class:`LibraryBuild`, which writes ``trajectories.h5`` (registry kind
``trajectories``), draws the figures and says what it built in one line.

Layout of ``trajectories.h5``: for every level of the grid ``traj/<level:.3f>/{t, q, qd, qdd,
tau}`` and, per level row, ``levels``, ``kind``, ``duration``, ``nominal_duration``,
``retimed``, ``ok``, ``n_samples``, ``peak_torque``, ``rms_torque``, ``peak_velocity``,
``margins/{position, velocity, torque_peak, torque_rms}`` (L, nv); ``joint_names``, the limits
(``limits/*``), the gestures' via points (``plans/<kind>/{s, q}``) and the demonstrations
(``demo/<kind>/{t, tags, filtered, q_human, q_robot, head}``, plus ``truth``/``q_truth`` for the
synthetic teacher). Root attributes: ``rate_hz``, ``n_levels``, ``demo_source``, ``plan_meta``,
``retimed_levels``, ``robot`` (the URDF's path); the stored config is the ``[trajectory]``
section.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..artefacts import input_record, is_current, write_artefact
from ..errors import ConfigError, InputError
from ..registry import ARTEFACTS
from ..threads import stage_threads
from ._gesture import GesturePlan, Trajectory, level_grid, plan_from_demonstration
from ._library import build_trajectories, level_key
from ._robot import Limits, Robot, load_robot, urdf_path
from ._settings import TrajectorySettings
from ._teacher import Demonstration, read_tags_csv, synthesize_demonstration
from ._verify import CHECKS, verify_trajectory

__all__ = [
    "PLOT_FILES",
    "LibraryBuild",
    "build_trajectory_library",
    "demonstrations",
    "library_inputs",
    "library_is_current",
    "robot_and_limits",
]

#: figures every build with plots writes (the demonstrations are always a happy and a sad one)
PLOT_FILES = ("trajectory_right_arm.png", "trajectory_left_arm.png", "trajectory_stick.png",
              "trajectory_demo_happy.png", "trajectory_demo_sad.png")

#: the two gestures, in the order their random sub-streams are drawn
_KINDS = ("happy", "sad")


def _scaled(robot: Robot, settings: TrajectorySettings) -> Limits:
    return robot.limits.scaled(float(settings.torque_scale), float(settings.velocity_scale))


def robot_and_limits(settings: TrajectorySettings) -> tuple[Robot, Limits]:
    """The robot of ``settings`` (``urdf``, ``armature``) and its limits scaled by
    ``torque_scale`` / ``velocity_scale``."""
    robot = load_robot(settings.robot_urdf, float(settings.armature))
    return robot, _scaled(robot, settings)


def demonstrations(settings: TrajectorySettings, rng: np.random.Generator
                   ) -> dict[str, Demonstration]:
    """The happy and sad demonstrations: the user's CSV where ``happy_csv``/``sad_csv`` is set,
    else the synthetic teacher (seed §6.A; one sub-stream of ``rng`` per gesture, happy first,
    drawn whether or not a CSV replaces it, so a CSV does not change the other gesture)."""
    out = {}
    for kind in _KINDS:
        sub = np.random.default_rng(rng.integers(0, 2**63 - 1))
        csv_path = getattr(settings, f"{kind}_csv")
        if csv_path:
            out[kind] = read_tags_csv(csv_path, kind)
        else:
            out[kind] = synthesize_demonstration(
                kind, sub, duration=float(settings.demo_duration_s),
                fps=float(settings.demo_fps), noise=float(settings.tag_noise_m),
                drop_prob=float(settings.drop_prob), upper_arm=float(settings.human_upper_arm_m),
                forearm=float(settings.human_forearm_m))
    return out


def library_inputs(settings: TrajectorySettings) -> list[Path]:
    """The files a library is made from: the tag CSVs set, then the robot's URDF (the packaged
    one too: editing it must trigger a rebuild).

    Raises
    ------
    InputError
        A CSV or URDF that does not exist.
    """
    files = [Path(p) for p in (settings.happy_csv, settings.sad_csv) if p]
    for p in files:
        if not p.is_file():
            raise InputError(f"{p}: file does not exist")
    return [*files, urdf_path(settings.robot_urdf)]


def _config(settings: TrajectorySettings) -> dict:
    """The config text an artefact stores: the ``[trajectory]`` section."""
    return {TrajectorySettings.SECTION: settings.as_config()}


def library_is_current(path: str | Path, *, settings: TrajectorySettings, seed: int | None,
                       plots: bool = True) -> bool:
    """Whether ``path`` was built with these settings, seed and input files (and, with
    ``plots``, its figures :data:`PLOT_FILES` exist in ``<path's folder>/plots``).

    Raises
    ------
    InputError
        An input file of ``settings`` that does not exist (:func:`library_inputs`).
    """
    p = Path(path)
    inputs = library_inputs(settings)
    drawn = not plots or all((p.parent / "plots" / f).is_file() for f in PLOT_FILES)
    return drawn and is_current(p, ARTEFACTS["trajectories"], _config(settings), inputs, seed)


@dataclass
class LibraryBuild:
    """A built, verified trajectory library (:func:`build_trajectory_library`).

    Attributes
    ----------
    settings : TrajectorySettings
    robot : Robot
    limits : Limits
        The robot's limits scaled by the settings, which every trajectory passed.
    demos : dict of str to Demonstration
        ``"happy"``, ``"sad"``.
    intermediate : dict of str to dict of ndarray
        Per gesture, :func:`plan_from_demonstration`'s ``filtered`` (T, 2, 3, 3),
        ``filtered_vel``, ``q_human`` (T, 8) and ``q_robot`` (T, nv).
    plans : dict of str to GesturePlan
    trajectories : list of Trajectory
        One per grid level, verified (``.report``, ``.tau``).
    """

    settings: TrajectorySettings
    robot: Robot
    limits: Limits
    demos: dict[str, Demonstration]
    intermediate: dict[str, dict[str, np.ndarray]]
    plans: dict[str, GesturePlan]
    trajectories: list[Trajectory]

    @property
    def retimed(self) -> list[Trajectory]:
        """The trajectories slowed down below the level law's speed to pass the checks."""
        return [t for t in self.trajectories if abs(t.duration - t.nominal_duration) > 1e-12]

    # -- the artefact ----------------------------------------------------------------------
    def arrays(self) -> tuple[dict[str, np.ndarray], dict[str, str]]:
        """Datasets and their units (layout in the module docstring)."""
        trajs, limits = self.trajectories, self.limits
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
            k = level_key(t.level)
            for name, unit in (("t", "s"), ("q", "rad"), ("qd", "rad/s"), ("qdd", "rad/s^2"),
                               ("tau", "N m")):
                arrays[f"{k}/{name}"] = getattr(t, name)
                units[f"{k}/{name}"] = unit
        for kind, plan in self.plans.items():
            arrays[f"plans/{kind}/s"] = plan.s
            arrays[f"plans/{kind}/q"] = plan.q
            units[f"plans/{kind}/q"] = "rad"
        assert arrays["peak_torque"].shape == (L, nv)
        for kind, demo in self.demos.items():
            d, inter = f"demo/{kind}", self.intermediate[kind]
            arrays.update({f"{d}/t": demo.t, f"{d}/tags": demo.tags, f"{d}/head": demo.head,
                           f"{d}/filtered": inter["filtered"], f"{d}/q_human": inter["q_human"],
                           f"{d}/q_robot": inter["q_robot"]})
            units.update({f"{d}/t": "s", f"{d}/tags": "m", f"{d}/filtered": "m",
                          f"{d}/head": "rad", f"{d}/q_human": "rad", f"{d}/q_robot": "rad"})
            if demo.truth is not None:
                arrays[f"{d}/truth"], units[f"{d}/truth"] = demo.truth, "m"
                arrays[f"{d}/q_truth"], units[f"{d}/q_truth"] = demo.q_truth, "rad"
        return arrays, units

    def attrs(self) -> dict:
        """The root attributes besides the standard ones."""
        return {"rate_hz": float(self.settings.rate_hz), "n_levels": len(self.trajectories),
                "demo_source": {k: d.source for k, d in self.demos.items()},
                "plan_meta": {k: p.meta for k, p in self.plans.items()},
                "retimed_levels": [round(t.level, 6) for t in self.retimed],
                "robot": self.robot.name}

    def write(self, path: str | Path, *, seed: int | None = None) -> Path:
        """Write ``trajectories.h5`` to ``path`` (atomically).

        Parameters
        ----------
        path : path-like
        seed : int, optional
            The run seed the demonstrations' random stream came from (stored for
            :func:`library_is_current`).
        """
        arrays, units = self.arrays()
        inputs = library_inputs(self.settings)
        return write_artefact(path, ARTEFACTS["trajectories"], arrays, attrs=self.attrs(),
                              units=units, config=_config(self.settings), seed=seed,
                              inputs=[input_record(p) for p in inputs])

    # -- figures ---------------------------------------------------------------------------
    def _nearest(self, kind: str, level: float) -> Trajectory | None:
        cand = [t for t in self.trajectories if t.kind == kind]
        return min(cand, key=lambda t: abs(t.level - level)) if cand else None

    def plot(self, folder: str | Path) -> list[Path]:
        """Draw the figures into ``folder``: seed Figs. 11-12 (both arms' joints at the plotted
        happy and sad levels), Fig. 13 (the fastest gesture's left-arm torques, and the happy
        one played in ``plot_exaggerated_s``), a stick figure and each demonstration's tags.

        Returns
        -------
        list of Path
            The PNG files written (:data:`PLOT_FILES` among them).
        """
        from . import _plots as P  # matplotlib: only when drawing

        s, limits, names = self.settings, self.limits, self.limits.names
        plots = Path(folder)
        plots.mkdir(parents=True, exist_ok=True)
        shown = [t for t in (self._nearest("happy", float(s.plot_level_happy)),
                             self._nearest("sad", float(s.plot_level_sad))) if t is not None]
        out = [P.plot_arm_joints(shown, names, "right", plots / "trajectory_right_arm.png"),
               P.plot_arm_joints(shown, names, "left", plots / "trajectory_left_arm.png")]
        fastest = min((t for t in self.trajectories if t.kind != "rest"),
                      key=lambda t: t.duration, default=None)
        if fastest is not None:
            out.append(P.plot_torques(fastest, names, limits, "left",
                                      plots / "trajectory_torques_left.png"))
        ex_s = float(s.plot_exaggerated_s)
        if "happy" in self.plans and ex_s > 0:  # seed Fig. 13 shows "an exaggerated motion"
            ex = self.plans["happy"].sample(ex_s, float(s.rate_hz), level=5.0)
            rep = verify_trajectory(self.robot, limits, ex)
            out.append(P.plot_torques(
                ex, names, limits, "left", plots / "trajectory_torques_exaggerated.png",
                note=" (exaggerated" + ("" if rep.ok else ": fails the checks") + ")"))
        out.append(P.plot_stick(self.robot, shown, plots / "trajectory_stick.png"))
        for kind, demo in self.demos.items():
            out.append(P.plot_demo(demo.t, demo.tags, self.intermediate[kind]["filtered"],
                                   demo.truth, kind, plots / f"trajectory_demo_{kind}.png"))
        return out

    def summary(self) -> str:
        """One line: the levels, the tightest peak torque relative to its rating, retiming."""
        trajs, limits = self.trajectories, self.limits
        # the tightest joint relative to its own rating (arm 3 N m and head 1.12 N m differ)
        rel = np.stack([t.report.margins["torque_peak"] / limits.torque_peak for t in trajs])
        i, j = np.unravel_index(np.argmin(rel), rel.shape)
        worst = trajs[i]
        msg = (f"{len(trajs)} levels, all within limits; tightest peak torque "
               f"{worst.report.peak_torque[j]:.3f} of {limits.torque_peak[j]:.2f} N m "
               f"({limits.names[j]}, {worst.kind} level {worst.level:g})")
        retimed = self.retimed
        if retimed:
            r = max(retimed, key=lambda t: t.duration - t.nominal_duration)
            msg += (f"; retimed {len(retimed)} level(s), e.g. level {r.level:g} "
                    f"{r.nominal_duration:.2f} s -> {r.duration:.2f} s")
        return msg


@stage_threads()
def build_trajectory_library(*, settings: TrajectorySettings, rng: np.random.Generator | None,
                             robot: Robot | None = None,
                             demos: Mapping[str, Demonstration] | None = None,
                             progress: Callable[[Iterable], Iterable] | None = None
                             ) -> LibraryBuild:
    """Build and verify the gesture library of ``settings`` (seed §6).

    For each gesture: Kalman filter / RTS smoother on the tags, teacher IK (Equ. 19),
    retargeting with null-space joint-limit avoidance (Equ. 20-22) and via points (Equ. 16);
    then for every level of the grid the clamped-spline trajectory at the level law's duration
    (Equ. 17-18, §6.C), checked by RNEA torques (Equ. 23-30), velocity and range.

    Parameters
    ----------
    settings : TrajectorySettings
    rng : numpy.random.Generator or None
        The synthetic teacher's noise (the CLI's stream ``"trajectory.demonstrations"``); may be
        None when ``demos`` is given.
    robot : Robot, optional
        The robot of ``settings`` (``urdf``, ``armature``), loaded when not given.
    demos : mapping, optional
        ``{"happy": Demonstration, "sad": Demonstration}`` to use instead of
        :func:`demonstrations` (``rng`` then draws nothing).
    progress : callable, optional
        Wraps the iterable of levels (e.g. a progress bar).

    Returns
    -------
    LibraryBuild

    Raises
    ------
    LimitViolation
        A level's trajectory breaks a limit and ``settings.retime`` is off (or cannot fix it).
    InputError
        A tag CSV or URDF that is missing or malformed.
    """
    if robot is None:
        robot = load_robot(settings.robot_urdf, float(settings.armature))
    elif (robot.urdf.resolve() != urdf_path(settings.robot_urdf).resolve()
          or not np.all(robot.model.armature == float(settings.armature))):
        # the artefact stores the settings: a different robot would make it lie
        raise ConfigError(f"robot {robot.urdf} (armature {robot.model.armature[0]:g}) is not "
                          f"the one the settings name")
    limits = _scaled(robot, settings)
    if demos is None:
        demos = demonstrations(settings, rng)
    elif sorted(demos) != sorted(_KINDS):
        raise ConfigError(f"demonstrations must be {' and '.join(_KINDS)}, got {sorted(demos)}")
    demos = {k: demos[k] for k in _KINDS}
    plans, intermediate = {}, {}
    for kind, demo in demos.items():
        plans[kind], intermediate[kind] = plan_from_demonstration(demo, robot, limits, settings)
    trajs = build_trajectories(robot, limits, plans, settings, level_grid(settings),
                               progress=progress)
    return LibraryBuild(settings=settings, robot=robot, limits=limits, demos=demos,
                        intermediate=intermediate, plans=plans, trajectories=trajs)
