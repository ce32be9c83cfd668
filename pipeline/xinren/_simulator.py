r"""A simulated XIN-REN face robot: 7 servos under silicone skin moving 48 tracked points.

There is no XIN-REN here, so the seed's whole evaluation runs on this simulator. It is built to be
physically plausible and deliberately *not* of the form any fitted model assumes (not the energy
model of Eq. 2-8, not linear, not a cubic polynomial, not a network).

Channels (Table I), commands ``c_j`` in 0..255, rest vector ``C0``:
CH1 eyebrow up/down, CH2 cheek upward, CH3 eyelid opening/closing, CH4 eyeball right/left,
CH5 eyeball up/down, CH6 mouth opening/closing, CH7 mouth-corner contraction.

Equations, per frame of duration ``dt`` (10 fps while collecting, 30 fps while imitating):

1. Servo lag (first order, time constant ``tau_j``): ``x_j <- c_j + (x_j - c_j) exp(-dt/tau_j)``.
2. Linkage backlash (a play operator of half-width ``h_j``, i.e. rate-independent hysteresis):
   ``p_j <- clip(p_j, x_j - h_j, x_j + h_j)``.
3. Saturating, asymmetric transmission to an actuator travel in px,
   ``u_j = G_j^{\pm} tanh(kappa_j delta_j) / tanh(kappa_j r_j^{\pm})`` with
   ``delta_j = (p_j - c0_j)/255`` and ``r^+ = (255 - c0)/255``, ``r^- = c0/255``: the travel reaches
   ``+G^+`` at 255 and ``-G^-`` at 0, steepest at rest.
4. Spatial spreading: actuator ``j`` moves point ``i`` by ``u_j F_ij`` where ``F_j`` (48x2) is the
   actuator's displacement field over the rest layout: region masks with smooth profiles and
   Gaussian fall-off ``exp(-|p_i - a_j|^2 / 2 sigma^2)`` from its anchors (skin spreading).
5. Couplings and one-sided effects: mouth opening drags the jaw (weighted by how low a jaw point
   is, with a lateral narrowing) and pulls the mouth corners down and in; cheek raise pushes the
   lower eyelids and the mouth corners up; corner contraction stretches the lips and bunches the
   cheeks; the product ``(u_2/G_2^+)(u_7/G_7^+)`` lifts the corners and cheeks further (the two
   interact through the skin); lowering the brow also pulls the inner brows together (corrugator,
   ``relu(-u_1)``); looking down drags the upper lids more than looking up.
6. Skin stiffness: every point's summed displacement ``d`` is soft-limited,
   ``d <- D_r tanh(|d|/D_r) d/|d|`` with a per-region limit ``D_r``; the upper eyelid cannot pass
   the lower one (a smooth minimum keeps 0.5 px between them).
7. Rigid head motion: a similarity transform about the face centre with rotation, scale and shift
   each an AR(1) process over frames (``head_rot_deg``, ``head_scale``, ``head_shift_px``,
   correlation ``head_ar``).
8. Tracking noise: i.i.d. Gaussian ``noise_px`` per coordinate (about 1 px per point).

Assumptions (:class:`SimulatorAssumptions`, for the sensitivity study of issue 12,
:mod:`._sensitivity`; the defaults are the simulator above, and :class:`SimulatorSettings` does
not hold them, so no stage's stored config changes with them):

- ``combine = "add"`` (step 4-5 as above: the actuators' displacements add) or ``"quadrature"``:
  per coordinate the contributions ``t_k`` combine as ``sgn(z) sqrt|z|`` with
  ``z = sum_k sgn(t_k) t_k^2``, the superposition of "energies" that the seed's Eq. (8) assumes
  (``S = S0 + sgn(alpha E^C) sqrt|alpha E^C|``);
- ``saturation = False``: the transmission of step 3 is linear on each side (its
  ``kappa -> 0`` limit, ``u_j = G_j^{\pm} delta_j / r_j^{\pm}``) and step 6's skin soft-limit is
  off (the lid contact stays);
- ``symmetric = True``: each transmission has the same slope at rest on both sides (the mean of
  the two sides' slopes; the travel at 0 and 255 changes accordingly), as the energy model's one
  coefficient per servo and coordinate assumes;
- ``one_sided = False``: no brow-frown and look-down fields (they act for one direction of their
  servo only) and no lid contact;
- ``align = "translation"``: :meth:`FaceRobotSimulator.run` aligns the tracked shapes to ``S0``
  by moving the nose tip onto ``S0``'s only, instead of the similarity alignment (whose rotation
  and scale, fitted on all points, absorb part of every expression and mix x and y: Eq. 8 holds
  per coordinate). Only sound without head rotation and scale.

With ``quadrature``, no saturation, symmetric transmissions, ``coupling = 0``, no one-sided
effects and translation alignment the geometry is Eq. (8)'s form up to backlash, head motion and
noise.

The pipeline (not the simulator) then removes head motion by similarity alignment to ``S0`` on the
nose tip (:func:`~._align.align_to`). Every parameter is a field of :class:`SimulatorSettings`
(``[xinren.simulator]`` of ``configs/default.toml``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ._align import align_to
from ._layout import N_POINTS, NOSE_TIP, REGIONS, neutral_shape
from ._settings import SimulatorSettings

__all__ = ["ALIGNMENTS", "COMBINATIONS", "FaceRobotSimulator", "N_SERVOS", "SERVO_NAMES",
           "SimulatorAssumptions"]

#: how the actuators' displacement contributions combine (see :class:`SimulatorAssumptions`)
COMBINATIONS = ("add", "quadrature")
#: how tracked shapes are aligned to ``S0`` (see :class:`SimulatorAssumptions`)
ALIGNMENTS = ("similarity", "translation")

N_SERVOS = 7
SERVO_NAMES = ("CH1 eyebrow up/down", "CH2 cheek upward", "CH3 eyelid open/close",
               "CH4 eyeball right/left", "CH5 eyeball up/down", "CH6 mouth open/close",
               "CH7 mouth-corner contraction")

_SKIN_LIMIT = {"Mouth": 22.0, "Jaw": 22.0, "Eyebrow": 10.0, "Eyes": 8.0, "Cheek": 9.0,
               "Eyeball": 7.0}


@dataclass(frozen=True)
class SimulatorAssumptions:
    """The simulator's structural assumptions (module docstring); the defaults are the simulator
    every stage uses.

    Parameters
    ----------
    combine : {"add", "quadrature"}
        Actuator displacements add, or combine per coordinate as the signed root of the sum of
        signed squares (Eq. 8's superposition).
    saturation : bool
        tanh transmissions and the skin's soft limit (False: linear transmissions, no limit).
    symmetric : bool
        Each transmission has one slope at rest for both directions.
    one_sided : bool
        The one-sided brow-frown and look-down fields and the lid contact.
    align : {"similarity", "translation"}
        How :meth:`FaceRobotSimulator.run` aligns tracked shapes to ``S0``.
    """

    combine: str = "add"
    saturation: bool = True
    symmetric: bool = False
    one_sided: bool = True
    align: str = "similarity"

    def __post_init__(self) -> None:
        if self.combine not in COMBINATIONS:
            raise ConfigError(f"simulator combine must be one of {', '.join(COMBINATIONS)}, "
                              f"got {self.combine!r}")
        if self.align not in ALIGNMENTS:
            raise ConfigError(f"simulator align must be one of {', '.join(ALIGNMENTS)}, "
                              f"got {self.align!r}")
        for key in ("saturation", "symmetric", "one_sided"):
            if not isinstance(getattr(self, key), bool):
                raise ConfigError(f"simulator {key} must be true or false, "
                                  f"got {getattr(self, key)!r}")

    @property
    def is_default(self) -> bool:
        return self == SimulatorAssumptions()

    def record(self) -> dict[str, Any]:
        """As an artefact attribute stores it; ``SimulatorAssumptions(**record)`` reads it back."""
        return {"combine": self.combine, "saturation": self.saturation,
                "symmetric": self.symmetric, "one_sided": self.one_sided, "align": self.align}


@dataclass(frozen=True)
class _Parameters:
    """:class:`SimulatorSettings` as the float arrays the equations use (built once)."""

    rest: np.ndarray      # (7,) C0
    gain_pos: np.ndarray  # (7,) G+ px
    gain_neg: np.ndarray  # (7,) G- px
    kappa: np.ndarray     # (7,)
    lag_ms: np.ndarray    # (7,)
    backlash: np.ndarray  # (7,) counts
    coupling: float
    noise_px: float
    head_rot_deg: float
    head_scale: float
    head_shift_px: float
    head_ar: float

    @classmethod
    def of(cls, s: SimulatorSettings) -> "_Parameters":
        vec = lambda v: np.asarray(v, dtype=float)  # noqa: E731
        return cls(rest=vec(s.rest), gain_pos=vec(s.gain_pos), gain_neg=vec(s.gain_neg),
                   kappa=vec(s.kappa), lag_ms=vec(s.lag_ms), backlash=vec(s.backlash),
                   coupling=float(s.coupling), noise_px=float(s.noise_px),
                   head_rot_deg=float(s.head_rot_deg), head_scale=float(s.head_scale),
                   head_shift_px=float(s.head_shift_px), head_ar=float(s.head_ar))


def _gauss(p: np.ndarray, anchors: list[tuple[float, float]], sigma: float) -> np.ndarray:
    a = np.asarray(anchors, dtype=float)
    d2 = ((p[:, None, :] - a[None]) ** 2).sum(-1)
    return np.exp(-d2 / (2 * sigma**2)).max(axis=1)


def _fields(p0: np.ndarray) -> dict[str, np.ndarray]:
    """Per-unit-travel displacement fields (48, 2) of each actuator over the rest layout."""
    n = N_POINTS
    side = np.sign(p0[:, 0] - 50.0)  # -1 image-left, +1 image-right
    f = {k: np.zeros((n, 2)) for k in ("brow", "cheek", "lid", "eyelr", "eyeud", "mouth",
                                       "corner", "frown", "lookdown", "inter")}
    brows = list(REGIONS["Eyebrow"])
    f["brow"][brows, 1] = -np.array([0.8, 0.9, 1.0, 0.95, 0.85] + [0.85, 0.95, 1.0, 0.9, 0.8])
    upper = [23, 24, 25, 31, 32, 33]
    lower = [27, 28, 29, 35, 36, 37]
    prof = np.array([0.75, 1.0, 0.75] * 2)
    f["brow"][upper, 1] = -0.25 * prof
    f["brow"][[22, 26, 30, 34], 1] = -0.08
    inner_brows = [15, 16, 17, 18]
    f["frown"][inner_brows, 0] = -side[inner_brows] * np.array([0.25, 0.4, 0.4, 0.25])
    f["frown"][inner_brows, 1] = np.array([0.1, 0.2, 0.2, 0.1])

    cheeks = list(REGIONS["Cheek"])
    f["cheek"][cheeks] = np.c_[0.3 * side[cheeks], -np.ones(4)]
    f["cheek"][lower, 1] = -0.45 * prof
    f["cheek"][[3, 4]] = np.c_[0.1 * side[[3, 4]], -0.3 * np.ones(2)]
    jaw = list(REGIONS["Jaw"])
    gj = _gauss(p0[jaw], [(22.0, 82.0), (33.0, 95.0), (67.0, 95.0), (78.0, 82.0)], 14.0)
    f["cheek"][jaw, 1] = -0.3 * gj

    f["lid"][upper, 1] = -prof
    f["lid"][lower, 1] = 0.25 * prof

    f["eyelr"][[0, 1], 0] = 1.0
    f["eyeud"][[0, 1], 1] = -1.0
    f["eyeud"][upper, 1] = -0.3 * prof
    f["lookdown"][upper, 1] = -0.15 * prof  # extra drag of the lids when looking down (u5 < 0)

    lower_lip = [41, 42, 43]
    f["mouth"][lower_lip, 1] = 1.0
    wj = np.clip((p0[jaw, 1] - 95.0) / 47.0, 0.0, 1.0) ** 0.8
    f["mouth"][jaw, 1] = wj
    f["mouth"][jaw, 0] = -0.12 * (p0[jaw, 0] - 50.0) / 50.0 * wj
    f["mouth"][[3, 4]] = np.c_[-0.1 * side[[3, 4]], 0.35 * np.ones(2)]
    f["mouth"][[38, 39, 40], 1] = -0.1
    f["mouth"][[45, 46], 1] = 0.12

    f["corner"][[3, 4]] = np.c_[0.85 * side[[3, 4]], -0.5 * np.ones(2)]
    lips = [38, 39, 40, 41, 42, 43]
    gl = _gauss(p0[lips], [(36.0, 112.0), (64.0, 112.0)], 9.0)
    f["corner"][lips] = np.c_[0.5 * side[lips] * gl, -0.3 * gl]
    f["corner"][[45, 46]] = np.c_[0.2 * side[[45, 46]], -0.35 * np.ones(2)]
    f["corner"][[44, 47], 1] = -0.15
    gjc = _gauss(p0[jaw], [(36.0, 112.0), (64.0, 112.0)], 12.0)
    f["corner"][jaw] = np.c_[0.25 * np.sign(p0[jaw, 0] - 50.0) * gjc, -0.1 * gjc]

    f["inter"][[3, 4], 1] = -1.0
    f["inter"][cheeks, 1] = -0.5
    return f


class FaceRobotSimulator:
    """The simulated head: servo dynamics, skin geometry, head motion and tracking noise.

    Parameters
    ----------
    settings : SimulatorSettings
        ``[xinren.simulator]``.
    rng : numpy.random.Generator
        Source of the tracking noise and head motion (the only randomness).
    assumptions : SimulatorAssumptions, optional
        Structural variants for the sensitivity study (default: none, the simulator above).
    """

    def __init__(self, settings: SimulatorSettings, rng: np.random.Generator,
                 assumptions: SimulatorAssumptions | None = None):
        if not isinstance(settings, SimulatorSettings):
            raise ConfigError("FaceRobotSimulator needs SimulatorSettings ([xinren.simulator]), "
                              f"got {type(settings).__name__}")
        self.settings = settings
        self.assumptions = SimulatorAssumptions() if assumptions is None else assumptions
        self._par = _Parameters.of(settings)
        self._gain = self._gains()
        self.rng = rng
        self.p0 = neutral_shape()
        self._f = _fields(self.p0)
        if not self.assumptions.one_sided:
            self._f["frown"] = np.zeros_like(self._f["frown"])
            self._f["lookdown"] = np.zeros_like(self._f["lookdown"])
        region = np.full(N_POINTS, np.inf)
        for name, idx in REGIONS.items():
            region[list(idx)] = _SKIN_LIMIT[name]
        self._limit = region
        self._upper = np.array([23, 24, 25, 31, 32, 33])
        self._lower = np.array([29, 28, 27, 37, 36, 35])  # the lower-lid point under each upper one
        self.reset()

    # -- state --------------------------------------------------------------------------------
    def reset(self, c: np.ndarray | None = None) -> None:
        """Put every servo (and its backlash) at ``c`` (default the rest ``C0``)."""
        c = self._par.rest if c is None else np.asarray(c, dtype=float)
        self._x = c.astype(float).copy()
        self._p = c.astype(float).copy()
        self._head = np.zeros(4)

    @property
    def rest(self) -> np.ndarray:
        return self._par.rest.copy()

    # -- geometry (pure) ----------------------------------------------------------------------
    def _gains(self) -> tuple[np.ndarray, np.ndarray]:
        """``(G+, G-)`` (7,) px; with ``symmetric`` rescaled so both sides have the mean of the
        two slopes at rest (``G kappa / tanh(kappa r)``, or ``G / r`` without saturation)."""
        pr = self._par
        if not self.assumptions.symmetric:
            return pr.gain_pos, pr.gain_neg
        r_pos, r_neg = (255.0 - pr.rest) / 255.0, pr.rest / 255.0
        if self.assumptions.saturation:
            per_slope = lambda r: np.tanh(pr.kappa * r) / pr.kappa  # noqa: E731  travel per slope
        else:
            per_slope = lambda r: r  # noqa: E731
        slope = 0.5 * (pr.gain_pos / per_slope(r_pos) + pr.gain_neg / per_slope(r_neg))
        return slope * per_slope(r_pos), slope * per_slope(r_neg)

    def travel(self, p: np.ndarray) -> np.ndarray:
        """Step 3: actuator travel ``u`` (N, 7) in px from effective servo positions ``p`` (N, 7)."""
        pr = self._par
        delta = (np.asarray(p, dtype=float) - pr.rest) / 255.0
        pos = delta >= 0
        r = np.where(pos, (255.0 - pr.rest) / 255.0, pr.rest / 255.0)
        g = np.where(pos, *self._gain)
        if not self.assumptions.saturation:
            return g * delta / r
        return g * np.tanh(pr.kappa * delta) / np.tanh(pr.kappa * r)

    def _quadrature(self, u: np.ndarray) -> np.ndarray:
        """Steps 4-5 under ``combine = "quadrature"``: (N, 48, 2), each coordinate the signed
        root of the sum of its contributions' signed squares (Eq. 8's superposition)."""
        f = self._f
        col = lambda k: u[:, k][:, None, None]  # noqa: E731
        inter = (np.maximum(u[:, 1], 0) / self._gain[0][1]) * \
            (np.maximum(u[:, 6], 0) / self._gain[0][6])
        terms = (col(0) * f["brow"], np.maximum(-col(0), 0.0) * f["frown"],
                 col(1) * f["cheek"], col(2) * f["lid"], col(3) * f["eyelr"],
                 col(4) * f["eyeud"], np.maximum(-col(4), 0.0) * f["lookdown"],
                 col(5) * f["mouth"], col(6) * f["corner"],
                 self._par.coupling * inter[:, None, None] * f["inter"])
        z = sum(t * np.abs(t) for t in terms)
        return np.sign(z) * np.sqrt(np.abs(z))

    def geometry(self, p: np.ndarray) -> np.ndarray:
        """Steps 3-6: the true (noise-free, head-fixed) shape for effective servo positions.

        Parameters
        ----------
        p : ndarray, shape (N, 7) or (7,)

        Returns
        -------
        ndarray, shape (N, 48, 2) (or (48, 2))
        """
        p = np.asarray(p, dtype=float)
        single = p.ndim == 1
        u = self.travel(np.atleast_2d(p))
        f = self._f
        pr = self._par
        col = lambda k: u[:, k][:, None, None]  # noqa: E731
        if self.assumptions.combine == "quadrature":
            d = self._quadrature(u)
        else:
            d = (col(0) * f["brow"] + np.maximum(-col(0), 0.0) * f["frown"]
                 + col(1) * f["cheek"] + col(2) * f["lid"] + col(3) * f["eyelr"]
                 + col(4) * f["eyeud"] + np.maximum(-col(4), 0.0) * f["lookdown"]
                 + col(5) * f["mouth"] + col(6) * f["corner"])
            # the coupling is normalised by the travel at full command (G+, or the symmetric one)
            inter = (np.maximum(u[:, 1], 0) / self._gain[0][1]) * \
                (np.maximum(u[:, 6], 0) / self._gain[0][6])
            d = d + pr.coupling * inter[:, None, None] * f["inter"]
        if not self.assumptions.saturation:
            s = self.p0[None] + d
        else:
            mag = np.linalg.norm(d, axis=-1, keepdims=True)
            lim = self._limit[None, :, None]
            with np.errstate(invalid="ignore", divide="ignore"):
                factor = np.where(mag > 1e-12, lim * np.tanh(mag / lim) / mag, 1.0)
            factor = np.where(np.isinf(lim), 1.0, factor)
            s = self.p0[None] + d * factor
        # the upper lid cannot pass the lower lid: smooth minimum with a 0.5 px gap
        yu, yl = s[:, self._upper, 1], s[:, self._lower, 1] - 0.5
        k = 0.5
        if self.assumptions.one_sided:
            s[:, self._upper, 1] = -k * np.logaddexp(-yu / k, -yl / k)
        return s[0] if single else s

    # -- driving and measuring ----------------------------------------------------------------
    def drive(self, commands: np.ndarray, dt: float) -> np.ndarray:
        """Steps 1-2: hold each command for one frame of ``dt`` s; return effective positions.

        Parameters
        ----------
        commands : ndarray, shape (T, 7)
            Servo commands, clipped to [0, 255] as the controller does.
        dt : float
            Frame duration in seconds.

        Returns
        -------
        ndarray, shape (T, 7)
            Effective (lagged, backlash-filtered) positions at the end of every frame.
        """
        c = np.clip(np.asarray(commands, dtype=float), 0.0, 255.0)
        keep = np.exp(-dt / (self._par.lag_ms / 1000.0))
        h = self._par.backlash
        out = np.empty_like(c)
        x, p = self._x, self._p
        for t in range(c.shape[0]):
            x = c[t] + (x - c[t]) * keep
            p = np.minimum(np.maximum(p, x - h), x + h)
            out[t] = p
        self._x, self._p = x, p
        return out

    def head_motion(self, n: int) -> np.ndarray:
        """Step 7: (n, 4) rotation (rad), log-scale, shift x, shift y as AR(1) processes."""
        pr = self._par
        sd = np.array([np.deg2rad(pr.head_rot_deg), pr.head_scale, pr.head_shift_px,
                       pr.head_shift_px])
        e = self.rng.standard_normal((n, 4)) * sd * np.sqrt(1.0 - pr.head_ar**2)
        # h[t] = a h[t-1] + e[t], run as a plain recursion: scipy.signal.lfilter computes the
        # same one multiply and one add per step, but importing scipy.signal costs react ~0.4 s
        a = float(pr.head_ar)
        out = np.empty_like(e)
        h = np.asarray(self._head, dtype=np.float64)
        for t in range(n):
            h = a * h + e[t]
            out[t] = h
        if n:
            self._head = out[-1].copy()
        return out

    def observe(self, true_shapes: np.ndarray) -> np.ndarray:
        """Steps 7-8: what the tracker reports, (T, 48, 2), before any alignment."""
        s = np.asarray(true_shapes, dtype=float)
        hm = self.head_motion(s.shape[0])
        c = np.array([50.0, 75.0])
        cos, sin = np.cos(hm[:, 0]), np.sin(hm[:, 0])
        rot = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (T,2,2)
        sc = np.exp(hm[:, 1])[:, None, None]
        moved = sc * np.einsum("tij,tpj->tpi", rot, s - c) + c + hm[:, None, 2:]
        return moved + self.rng.normal(0.0, self._par.noise_px, size=moved.shape)

    def _align(self, raw: np.ndarray, s0: np.ndarray) -> np.ndarray:
        """Tracked shapes (T, 48, 2) aligned to ``s0`` (similarity, or the nose tip's shift)."""
        if self.assumptions.align == "translation":
            return raw - raw[:, NOSE_TIP:NOSE_TIP + 1] + s0[NOSE_TIP]
        return align_to(raw, s0, NOSE_TIP)

    def run(self, commands: np.ndarray, dt: float, s0: np.ndarray | None = None) -> dict:
        """Drive, observe and (when ``s0`` is given) align a command sequence.

        Returns
        -------
        dict
            ``effective`` (T, 7), ``true`` (T, 48, 2) noise-free head-fixed shapes, ``raw``
            (T, 48, 2) tracked shapes, and ``aligned`` (T, 48, 2) when ``s0`` is given.
        """
        eff = self.drive(commands, dt)
        true = self.geometry(eff)
        raw = self.observe(true)
        out = {"effective": eff, "true": true, "raw": raw}
        if s0 is not None:
            out["aligned"] = self._align(raw, s0)
        return out

    def estimate_rest_shape(self, n_frames: int, dt: float) -> np.ndarray:
        """``S0``: the mean of ``n_frames`` tracked rest frames, aligned iteratively (GPA, 3 passes)."""
        if n_frames < 1:
            raise ConfigError("[xinren] rest_frames must be >= 1")
        self.reset()
        raw = self.run(np.tile(self._par.rest, (n_frames, 1)), dt)["raw"]
        s0 = raw[0]
        for _ in range(3):
            s0 = self._align(raw, s0).mean(axis=0)
        return s0
