"""The synthetic human teacher and the tag-recording CSV format (seed §6.A).

No motion capture exists here, so a human arm with the HOAP-3's joint structure (3-DOF shoulder:
pitch, roll, yaw; 1-DOF elbow; the seed's "same model as the HOAP arm") and human link lengths
performs the two gestures from keyframes. A camera sees three tags per arm (shoulder, elbow,
hand) at ``fps`` with Gaussian noise and dropped frames, while the teacher's trunk sways a little.
The head is not tagged in the seed's set-up, so the head keeps its keyframed motion.

CSV format of a user recording (metres, the teacher's trunk axes: x forward, y left, z up)::

    t,l_shoulder_x,l_shoulder_y,l_shoulder_z,l_elbow_x,...,l_hand_z,r_shoulder_x,...,r_hand_z

one row per frame, 19 columns, times in seconds strictly increasing; an empty or ``nan`` cell is
a missing observation.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from ..errors import ConfigError, InputError
from ._urdfgen import human_arm_urdf_text

__all__ = [
    "Demonstration",
    "GESTURES",
    "TAG_COLUMNS",
    "HumanArm",
    "read_tags_csv",
    "synthesize_demonstration",
    "write_tags_csv",
]

SIDES = ("left", "right")
TAGS = ("shoulder", "elbow", "hand")
TAG_COLUMNS = ["t"] + [f"{s[0]}_{tag}_{c}" for s in SIDES for tag in TAGS for c in "xyz"]

# Keyframes of the LEFT arm (shoulder pitch, roll, yaw, elbow; degrees) at normalised time s;
# the right arm mirrors roll and yaw. Head: (yaw, pitch) degrees, pitch negative = looking down.
_REST_ARM = (85.0, 8.0, 0.0, -20.0)
GESTURES: dict[str, dict[str, list]] = {
    # happy: both arms come up and wave (elbow and shoulder yaw swing), the head turns side to side
    "happy": {
        "arm": [(0.00, _REST_ARM), (0.12, (50.0, 25.0, 0.0, -40.0)),
                (0.22, (-20.0, 45.0, 10.0, -70.0)), (0.32, (-35.0, 50.0, 25.0, -95.0)),
                (0.42, (-35.0, 45.0, -15.0, -50.0)), (0.52, (-35.0, 50.0, 25.0, -95.0)),
                (0.62, (-35.0, 45.0, -15.0, -50.0)), (0.72, (-35.0, 50.0, 25.0, -95.0)),
                (0.86, (30.0, 30.0, 0.0, -50.0)), (1.00, _REST_ARM)],
        "head": [(0.00, (0.0, 0.0)), (0.15, (0.0, 8.0)), (0.30, (25.0, 8.0)), (0.45, (-25.0, 5.0)),
                 (0.60, (25.0, 8.0)), (0.75, (-25.0, 5.0)), (0.88, (0.0, 3.0)), (1.00, (0.0, 0.0))],
    },
    # sad: a slow movement, forearms drawn in towards the chest, the head lowered
    "sad": {
        "arm": [(0.00, _REST_ARM), (0.30, (60.0, 15.0, 0.0, -50.0)),
                (0.55, (45.0, 10.0, 30.0, -85.0)), (0.78, (60.0, 10.0, 15.0, -60.0)),
                (1.00, _REST_ARM)],
        "head": [(0.00, (0.0, 0.0)), (0.30, (0.0, -30.0)), (0.50, (-10.0, -35.0)),
                 (0.70, (10.0, -35.0)), (0.88, (0.0, -20.0)), (1.00, (0.0, 0.0))],
    },
}


def keyframe_spline(kind: str, part: str) -> CubicSpline:
    """Clamped cubic spline through a gesture's keyframes over s in [0, 1] (radians).

    For ``part="arm"`` the output has 8 columns: left (pitch, roll, yaw, elbow), right (same),
    the right arm mirroring roll and yaw; for ``part="head"`` 2 columns (yaw, pitch).
    """
    if kind not in GESTURES:
        raise ConfigError(f"unknown gesture {kind!r} (known: {', '.join(GESTURES)})")
    frames = GESTURES[kind][part]
    s = np.array([f[0] for f in frames])
    vals = np.radians(np.array([f[1] for f in frames], dtype=float))
    if part == "arm":
        right = vals * np.array([1.0, -1.0, -1.0, 1.0])
        vals = np.concatenate([vals, right], axis=1)
    return CubicSpline(s, vals, bc_type="clamped", axis=0)


@dataclass
class Demonstration:
    """A teacher's recording of one gesture.

    Attributes
    ----------
    kind : str
        "happy" or "sad".
    t : ndarray, shape (T,)
        Frame times, s.
    tags : ndarray, shape (T, 2, 3, 3)
        Observed tags [arm (left, right), tag (shoulder, elbow, hand), xyz], m; NaN = missing.
    truth : ndarray or None, shape (T, 2, 3, 3)
        Noise-free tags (synthetic teacher only).
    q_truth : ndarray or None, shape (T, 8)
        The teacher's true arm joint angles (synthetic only), rad.
    head : ndarray, shape (T, 2)
        Head yaw and pitch, rad (keyframed).
    source : str
        "synthetic" or the CSV path.
    """

    kind: str
    t: np.ndarray
    tags: np.ndarray
    head: np.ndarray
    truth: np.ndarray | None = None
    q_truth: np.ndarray | None = None
    source: str = "synthetic"
    meta: dict = field(default_factory=dict)


class HumanArm:
    """Kinematics of the teacher's two arms (Pinocchio model of :func:`human_arm_urdf_text`)."""

    def __init__(self, upper_arm: float, forearm: float, shoulder_half_width: float = 0.18,
                 shoulder_height: float = 0.45):
        if not (0.05 < upper_arm < 1.0 and 0.05 < forearm < 1.0):
            raise ConfigError(f"[trajectory] human link lengths must be 0.05-1 m, got "
                              f"{upper_arm}, {forearm}")
        self.upper_arm, self.forearm = float(upper_arm), float(forearm)
        self.model = pin.buildModelFromXML(
            human_arm_urdf_text(upper_arm, forearm, shoulder_half_width, shoulder_height))
        self.data = self.model.createData()
        self.idx = {s: np.array([self.model.joints[self.model.getJointId(f"{s[0]}_{j}")].idx_q
                                 for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw",
                                           "elbow")]) for s in SIDES}
        self.frames = {s: [self.model.getFrameId(f"{s[0]}_shoulder_pitch_link"),
                           self.model.getFrameId(f"{s[0]}_elbow_link"),
                           self.model.getFrameId(f"{s[0]}_hand")] for s in SIDES}

    def q_full(self, q8: np.ndarray) -> np.ndarray:
        """Model configuration from (left 4, right 4) joint angles."""
        q = np.zeros(self.model.nq)
        q[self.idx["left"]] = q8[:4]
        q[self.idx["right"]] = q8[4:]
        return q

    def tags(self, q8: np.ndarray) -> np.ndarray:
        """Tag positions (2, 3, 3) for joint angles ``q8`` (8,)."""
        pin.framesForwardKinematics(self.model, self.data, self.q_full(q8))
        return np.array([[self.data.oMf[f].translation.copy() for f in self.frames[s]]
                         for s in SIDES])


def synthesize_demonstration(kind: str, rng: np.random.Generator, *, duration: float = 8.0,
                             fps: float = 30.0, noise: float = 0.01, drop_prob: float = 0.05,
                             upper_arm: float = 0.30, forearm: float = 0.28,
                             sway: float = 0.01) -> Demonstration:
    """Record the synthetic teacher performing ``kind``.

    Parameters
    ----------
    kind : {"happy", "sad"}
    rng : numpy.random.Generator
        Noise, dropped frames and the trunk-sway phase.
    duration : float
        Length of the demonstration, s.
    fps : float
        Camera rate, 25-30 Hz in the seed's set-up.
    noise : float
        Standard deviation of each tag coordinate, m.
    drop_prob : float
        Probability that a frame is lost (all its tags NaN).
    upper_arm, forearm : float
        The teacher's shoulder-elbow and elbow-hand lengths, m.
    sway : float
        Amplitude of the teacher's trunk sway, m (moves all tags together).

    Returns
    -------
    Demonstration
    """
    if duration <= 0 or fps <= 0 or noise < 0 or not 0 <= drop_prob < 0.5:
        raise ConfigError("[trajectory] demo_duration_s, demo_fps must be > 0, tag_noise_m >= 0, "
                          "drop_prob in [0, 0.5)")
    arm = HumanArm(upper_arm, forearm)
    n = int(math.floor(duration * fps)) + 1
    t = np.arange(n) / fps
    s = t / t[-1]
    q = keyframe_spline(kind, "arm")(s)
    head = keyframe_spline(kind, "head")(s)
    phase = rng.uniform(0, 2 * np.pi, size=3)
    trunk = sway * np.stack([np.sin(2 * np.pi * 0.3 * t + phase[0]),
                             0.7 * np.sin(2 * np.pi * 0.2 * t + phase[1]),
                             0.3 * np.sin(2 * np.pi * 0.5 * t + phase[2])], axis=1)
    truth = np.stack([arm.tags(qk) for qk in q]) + trunk[:, None, None, :]
    tags = truth + rng.normal(0.0, noise, size=truth.shape) if noise > 0 else truth.copy()
    dropped = rng.random(n) < drop_prob
    dropped[[0, -1]] = False  # keep the ends observed so the recording's span is known
    tags[dropped] = np.nan
    return Demonstration(kind=kind, t=t, tags=tags, head=head, truth=truth, q_truth=q,
                         meta={"upper_arm": upper_arm, "forearm": forearm, "fps": fps,
                               "noise": noise, "drop_prob": drop_prob,
                               "dropped": int(dropped.sum())})


def write_tags_csv(path: str | Path, t: np.ndarray, tags: np.ndarray) -> Path:
    """Write tags ``(T, 2, 3, 3)`` in the CSV format above (NaN as an empty cell)."""
    p = Path(path)
    with open(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(TAG_COLUMNS)
        flat = np.asarray(tags, dtype=float).reshape(len(t), -1)
        for ti, row in zip(t, flat):
            w.writerow([f"{ti:.6f}"] + ["" if not np.isfinite(v) else f"{v:.6f}" for v in row])
    return p


def read_tags_csv(path: str | Path, kind: str, head_kind: str | None = None,
                  min_frames: int = 10) -> Demonstration:
    """Read a user's tag recording; the head follows the keyframes of ``head_kind`` (default
    ``kind``) stretched over the recording.

    Raises
    ------
    InputError
        Missing/unreadable file, missing or unknown columns, a non-numeric cell (row and column
        named), times not strictly increasing, too few frames, a tag never observed.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: tag CSV does not exist")
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{p}: cannot read tag CSV ({exc})") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{p}: tag CSV is empty")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in TAG_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{p}: tag CSV header lacks column(s) {', '.join(missing[:4])}"
                         f"{' ...' if len(missing) > 4 else ''} (expected {','.join(TAG_COLUMNS[:4])},...)")
    extra = [c for c in header if c not in TAG_COLUMNS]
    if extra:
        raise InputError(f"{p}: tag CSV has unknown column(s) {', '.join(extra[:4])}")
    order = [header.index(c) for c in TAG_COLUMNS]
    data = np.empty((len(rows) - 1, len(TAG_COLUMNS)))
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise InputError(f"{p}: line {i}: {len(r)} cells, header has {len(header)}")
        for j, col in enumerate(order):
            cell = r[col].strip()
            if cell == "" or cell.lower() == "nan":
                if j == 0:
                    raise InputError(f"{p}: line {i}: missing time 't'")
                data[i - 2, j] = np.nan
                continue
            try:
                data[i - 2, j] = float(cell)
            except ValueError:
                raise InputError(f"{p}: line {i}, column {TAG_COLUMNS[j]!r}: not a number "
                                 f"({cell!r})") from None
            if not math.isfinite(data[i - 2, j]):
                raise InputError(f"{p}: line {i}, column {TAG_COLUMNS[j]!r}: not finite")
    if data.shape[0] < min_frames:
        raise InputError(f"{p}: tag CSV has {data.shape[0]} frames, need at least {min_frames}")
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        bad = int(np.argmax(np.diff(t) <= 0)) + 3
        raise InputError(f"{p}: line {bad}: times must be strictly increasing")
    tags = data[:, 1:].reshape(-1, 2, 3, 3)
    never = ~np.isfinite(tags).any(axis=0).all(axis=-1)
    if never.any():
        a, g = np.argwhere(never)[0]
        raise InputError(f"{p}: tag {SIDES[a][0]}_{TAGS[g]} is never observed")
    if np.nanmax(np.abs(tags)) > 5.0:
        raise InputError(f"{p}: tag coordinates above 5 m: the CSV must be in metres")
    s = (t - t[0]) / (t[-1] - t[0])
    head = keyframe_spline(head_kind or kind, "head")(s)
    return Demonstration(kind=kind, t=t - t[0], tags=tags, head=head, source=str(p),
                         meta={"fps": float((len(t) - 1) / (t[-1] - t[0]))})
