"""Seed 003 §7.3's approach/avoid grid as a :class:`gymnasium.Env`.

How the thesis' sentences are read (where it is ambiguous, the choice is a ``[policy]`` key):

- "a graphically rendered 9x9 square grid", "8 possible actions (up, down, right, left and
  diagonally in all directions)": cells ``(x, y)``, ``0 <= x, y < grid_size``, y up; direction
  ``k`` (0..7) points along ``k x 45°`` counter-clockwise from +x (:data:`DIRECTIONS`). A step off
  the grid leaves the agent where it is.
- "a positive person was added … to act as the goal": reaching it (the agent on its cell) is
  rewarded 0 and ends the episode ("once the person was reached, the program would terminate").
- "a greater punishment if it took an action which distanced it from the person and a smaller
  punishment by going in the right direction": a step that lowers the Euclidean distance to the
  positive person costs ``punish_toward``, any other (sideways, away, into a wall) ``punish_away``.
  Table 2, which lists the values, is not in the seed's text: 1 and 2 are our defaults.
- "a negative person … in the center-parts of the grid": it stands on a cell of the central
  ``(2 negative_region + 1)²`` block, drawn each episode. "The program would not terminate if the
  agent stepped on the negative person …, but rather issue a very high punishment":
  ``punish_negative`` (100) is added to a step that ends within ``negative_radius`` (Chebyshev) of
  it. The thesis explains that on the grid "it appears as if the agent steps on the cell of the
  negative person" when it comes near, so the default radius 0 punishes that cell; 1 also punishes
  the 8 cells next to it (then the agent cannot see the zone before it is in it, see below).
- "the positive person is associated to a vector that indicates where he is located. Both of these
  vectors' angles are measured with respect to the robot's x-axis and the difference between them
  are presented in the form of a number (0-7). Every number represented a 45° angle" (Table 3,
  Fig. 11): the angle code is ``(bearing - heading) / 45°`` to the nearest integer, mod 8
  (``angle_bins = "floor"``: rounded down), with the robot's direction vector (heading) the
  direction of its last step. With the thesis' absolute actions that state does not say which
  action faces the person (the heading is not in it): ``angle_frame = "heading"`` (the default)
  therefore reads action ``k`` in the robot's own frame (turn by ``k x 45°``, then step), as the
  thesis' Gazebo controller turns by the angle and drives (ω = θ/θmax, v = d/dmax);
  ``"grid"`` keeps absolute actions and measures the code from +x; ``"literal"`` keeps both as
  written (to measure what that costs).
- "a discrete distance to the person using the formula sqrt(x² + y²)": that distance rounded to
  whole cells (``distance_code = "rounded"``, the default) or one state value per distinct
  distance of the integer offsets (``"exact"``).
- "the subject … changed position after every iteration": the positive person is drawn anew each
  episode; the agent starts on ``agent_start`` (the lower-left corner, where the thesis' Gazebo
  robot starts; ``[]`` = anywhere) with a random heading.
- "The Q-table is initially empty" (``q_init``): see :func:`~._train.q_learning`.
- "the angle to the negative person was only received by the agent if the agent came within an
  area of 1x1 horizontally or vertically and 1.42 diagonally": within Chebyshev
  ``negative_sight`` (1) the state holds the near flag and the negative's angle code, 8 meaning
  "on its cell"; farther, flag 0 and code 0. The negative's distance is not part of the state (the
  thesis' list of states has none).

States are the combinations the thesis lists: distance to the positive person, its angle code,
whether the negative person is near, and its angle code — one :class:`gymnasium.spaces.Discrete`
index (:meth:`ApproachAvoidEnv.decode` splits it). The underlying configuration (agent cell and
heading, both people's cells) is what :mod:`._optimal` solves exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..errors import ConfigError
from ._settings import PolicySettings

__all__ = ["ACTION_NAMES", "DIRECTIONS", "ApproachAvoidEnv", "Geometry", "N_ACTIONS",
           "N_ANGLES", "N_NEGATIVE_CODES"]

#: direction k -> (dx, dy): k x 45° counter-clockwise from +x (y up)
DIRECTIONS: tuple[tuple[int, int], ...] = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1),
                                           (0, -1), (1, -1))
N_ACTIONS = 8
#: Table 3's angle codes
N_ANGLES = 8
#: the negative person's code: 0-7 its angle when near, 8 = the agent is on its cell
N_NEGATIVE_CODES = 9
ON_NEGATIVE = 8
#: action names per angle frame: turn-and-step in the robot's frame, compass steps on the grid
ACTION_NAMES = {
    "heading": ("ahead", "ahead-left", "left", "back-left", "back", "back-right", "right",
                "ahead-right"),
    "grid": ("right", "up-right", "up", "up-left", "left", "down-left", "down", "down-right"),
}
ACTION_NAMES["literal"] = ACTION_NAMES["grid"]

Cell = tuple[int, int]


@dataclass(frozen=True)
class Geometry:
    """The grid's state coding, moves and rewards, as lookup tables (built once per settings).

    Offsets ``(dx, dy)`` between two cells, each in ``-(g-1)..g-1``, are flattened to
    ``(dx + g - 1) * w + (dy + g - 1)`` with ``w = 2 g - 1``.

    Attributes
    ----------
    settings : PolicySettings
    distances : ndarray, shape (n_distances,)
        The distance (cells) each distance code stands for.
    dist_code : ndarray, shape (w * w,)
        Distance code of each offset.
    angle_code : ndarray, shape (8, w * w)
        Table 3's code of an offset seen with heading h (``angle_frame = "grid"``: every row is
        the heading-0 one).
    """

    settings: PolicySettings
    distances: np.ndarray
    dist_code: np.ndarray
    angle_code: np.ndarray

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def from_settings(cls, settings: PolicySettings) -> "Geometry":
        g = int(settings.grid_size)
        r = np.arange(-(g - 1), g)
        dx, dy = (a.ravel() for a in np.meshgrid(r, r, indexing="ij"))
        d2 = dx * dx + dy * dy
        if settings.distance_code == "exact":
            distances_sq, dist_code = np.unique(d2, return_inverse=True)
            distances = np.sqrt(distances_sq.astype(float))
        else:
            rounded = np.floor(np.sqrt(d2) + 0.5).astype(int)  # half up, never a tie for √ints
            distances, dist_code = np.unique(rounded, return_inverse=True)
            distances = distances.astype(float)
        # bearing in units of 45°, exact on the axes and diagonals (the floor bins' edges)
        bearing = np.degrees(np.arctan2(dy, dx)) / 45.0
        bearing = np.where(d2 == 0, 0.0, np.round(bearing, 9))
        codes = np.empty((N_ANGLES, dx.size), dtype=np.int64)
        for h in range(N_ANGLES):
            rel = bearing - (0 if settings.angle_frame == "grid" else h)
            # sqrt-of-integer angles never fall on k x 45° + 22.5°, so "nearest" has no ties
            q = np.floor(rel + 0.5) if settings.angle_bins == "nearest" else np.floor(rel)
            codes[h] = np.mod(q, N_ANGLES).astype(np.int64)
        return cls(settings, distances, dist_code.astype(np.int64), codes)

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def grid(self) -> int:
        return int(self.settings.grid_size)

    @property
    def width(self) -> int:
        return 2 * self.grid - 1

    @property
    def n_distances(self) -> int:
        return len(self.distances)

    @property
    def n_observations(self) -> int:
        return self.n_distances * N_ANGLES * 2 * N_NEGATIVE_CODES

    def offset(self, dx: Any, dy: Any) -> Any:
        """Flat offset index of ``(dx, dy)`` (ints or arrays)."""
        g = self.grid
        return (dx + g - 1) * self.width + (dy + g - 1)

    # -- the state -----------------------------------------------------------------------------
    def encode(self, distance: Any, angle: Any, near: Any, negative: Any) -> Any:
        """Observation index of (distance code, angle code, near flag, negative code)."""
        return ((distance * N_ANGLES + angle) * 2 + near) * N_NEGATIVE_CODES + negative

    def decode(self, obs: int) -> tuple[int, int, int, int]:
        """``(distance code, angle code, near flag, negative code)`` of an observation index."""
        rest, negative = divmod(int(obs), N_NEGATIVE_CODES)
        rest, near = divmod(rest, 2)
        distance, angle = divmod(rest, N_ANGLES)
        return distance, angle, near, negative

    def negative_code(self, cheb: Any, angle: Any) -> tuple[Any, Any]:
        """``(near flag, negative code)`` from the Chebyshev distance to the negative person and
        its angle code (arrays or ints; ``cheb < 0`` = there is none)."""
        sight = int(self.settings.negative_sight)
        near = (cheb >= 0) & (cheb <= sight)
        code = np.where(cheb == 0, ON_NEGATIVE, np.where(near, angle, 0))
        return near.astype(np.int64), code.astype(np.int64)

    def observe(self, agent: Cell, heading: int, positive: Cell,
                negative: Cell | None) -> int:
        """The observation index of one configuration."""
        po = self.offset(positive[0] - agent[0], positive[1] - agent[1])
        d, a = int(self.dist_code[po]), int(self.angle_code[heading, po])
        if negative is None:
            near, code = 0, 0
        else:
            nx, ny = negative[0] - agent[0], negative[1] - agent[1]
            cheb = max(abs(nx), abs(ny))
            near_a, code_a = self.negative_code(np.asarray(cheb),
                                                self.angle_code[heading, self.offset(nx, ny)])
            near, code = int(near_a), int(code_a)
        return int(self.encode(d, a, near, code))

    # -- dynamics ------------------------------------------------------------------------------
    def move(self, agent: Cell, heading: int, action: int) -> tuple[Cell, int]:
        """The cell and heading after ``action`` (a step off the grid stays, having turned)."""
        h = (heading + action) % N_ACTIONS if self.settings.angle_frame == "heading" else action
        dx, dy = DIRECTIONS[h]
        x, y = agent[0] + dx, agent[1] + dy
        g = self.grid
        if not (0 <= x < g and 0 <= y < g):
            return agent, h
        return (x, y), h

    def reward(self, agent: Cell, new: Cell, positive: Cell,
               negative: Cell | None) -> tuple[float, bool, bool]:
        """Table 2 as read here: ``(reward, reached, hit)`` of the step ``agent -> new``
        (``hit``: it ended in the negative person's zone)."""
        s = self.settings
        reached = new == positive
        if reached:
            r = 0.0
        else:
            before = (positive[0] - agent[0]) ** 2 + (positive[1] - agent[1]) ** 2
            after = (positive[0] - new[0]) ** 2 + (positive[1] - new[1]) ** 2
            r = -float(s.punish_toward if after < before else s.punish_away)
        hit = negative is not None and max(abs(new[0] - negative[0]),
                                           abs(new[1] - negative[1])) <= s.negative_radius
        if hit:
            r -= float(s.punish_negative)
        return r, reached, hit

    def negative_cells(self) -> list[Cell]:
        """The cells the negative person may stand on (the central block), row-major."""
        c, r = self.grid // 2, int(self.settings.negative_region)
        return [(x, y) for x in range(c - r, c + r + 1) for y in range(c - r, c + r + 1)]

    def name(self, action: int) -> str:
        return ACTION_NAMES[self.settings.angle_frame][int(action)]


def _cell(value: Any, g: int, what: str) -> Cell:
    try:
        x, y = (int(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be a cell [x, y], got {value!r}") from None
    if not (0 <= x < g and 0 <= y < g):
        raise ConfigError(f"{what} {[x, y]} is off the {g}x{g} grid")
    return x, y


class ApproachAvoidEnv(gym.Env):
    """Approach the positive person, keep off the negative one (seed 003 §7.3; module docstring).

    Observation: ``Discrete(n)``, the index of (distance code, angle code, near flag, negative
    code) — :meth:`decode`. Action: ``Discrete(8)``, read per ``angle_frame``
    (:data:`ACTION_NAMES`). Reward: minus the punishments of Table 2. ``terminated`` when the
    agent reaches the positive person, ``truncated`` after ``max_steps`` steps.

    ``reset(seed=..., options=...)`` places the people at random (the person moves every
    episode): the negative person on a cell of the central block, the agent (unless
    ``agent_start``) and the positive person each on a free cell, uniformly, the agent's heading
    one of the 8 directions; ``options`` may fix
    ``"agent"``, ``"heading"``, ``"positive"`` and ``"negative"`` (None = no negative person).
    ``info`` holds the configuration (``agent``, ``heading``, ``positive``, ``negative``) and the
    step's ``event`` (``"reset"``, ``"step"``, ``"negative"``, ``"reached"``).

    Parameters
    ----------
    settings : PolicySettings, optional
        The ``[policy]`` settings (grid, punishments, state coding); default the defaults.
    render_mode : {"ansi"} or None
        ``"ansi"``: :meth:`render` returns the grid as text.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, settings: PolicySettings | None = None, render_mode: str | None = None):
        self.settings = s = settings if settings is not None else PolicySettings()
        if render_mode not in (None, "ansi"):
            raise ConfigError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode
        self.geometry = geo = Geometry.from_settings(s)
        self.observation_space = spaces.Discrete(geo.n_observations)
        self.action_space = spaces.Discrete(N_ACTIONS)
        g = geo.grid
        self._cells: list[Cell] = [(x, y) for x in range(g) for y in range(g)]
        self._neg_cells: list[Cell] = geo.negative_cells()
        self._neg_index = [x * g + y for x, y in self._neg_cells]
        start = s.agent_start
        self._start = int(start[0]) * g + int(start[1]) if start else None
        # plain-int tables from Geometry, by cell index (x * g + y): a step is a few list look-ups
        # (training runs ~10^6 of them); tests check them against Geometry's own methods
        n = len(self._cells)
        self._move = [[[0] * N_ACTIONS for _ in range(N_ACTIONS)] for _ in range(n)]
        for a, c in enumerate(self._cells):
            for h in range(N_ACTIONS):
                for k in range(N_ACTIONS):
                    (x, y), nh = geo.move(c, h, k)
                    self._move[a][h][k] = (x * g + y) * N_ACTIONS + nh
        cells = np.array(self._cells)
        self._d2 = ((cells[:, None] - cells[None]) ** 2).sum(-1).tolist()
        cheb = np.abs(cells[:, None] - cells[None]).max(-1)
        self._cheb = cheb.tolist()
        off = geo.offset(cells[None, :, 0] - cells[:, None, 0],
                         cells[None, :, 1] - cells[:, None, 1])                 # [a][p]
        # obs = (d x 8 + angle) x 18 + near x 9 + code: the positive's part and the negative's
        self._pos_part = ((geo.dist_code[off][None] * N_ANGLES + geo.angle_code[:, off])
                          * 2 * N_NEGATIVE_CODES).tolist()                          # [h][a][p]
        near, code = geo.negative_code(cheb[None], geo.angle_code[:, off])
        self._neg_part = (near * N_NEGATIVE_CODES + code).tolist()                  # [h][a][n]
        self._toward, self._away = -float(s.punish_toward), -float(s.punish_away)
        self._hit = -float(s.punish_negative)
        self._radius = int(s.negative_radius)
        self._max_steps = int(s.max_steps)
        self._agent, self._heading, self._positive = 0, 0, 1
        self._negative: int | None = None
        self._steps = 0

    # -- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        opts = options or {}
        n_cells = len(self._cells)
        # one call for every draw of the episode: negative, agent, positive, heading
        u0, u1, u2, u3 = self.np_random.random(4).tolist()
        if "negative" in opts:
            neg = opts["negative"]
            self._negative = None if neg is None else self._index(neg, "negative")
        else:
            self._negative = self._neg_index[int(u0 * len(self._neg_index))]
        taken = [] if self._negative is None else [self._negative]
        if "agent" in opts:
            self._agent = self._index(opts["agent"], "agent")
        elif self._start is not None:
            self._agent = self._start
        else:
            self._agent = _skip(int(u1 * (n_cells - len(taken))), taken)
        if "positive" in opts:
            self._positive = self._index(opts["positive"], "positive")
        else:
            others = sorted(set(taken) | {self._agent})
            self._positive = _skip(int(u2 * (n_cells - len(others))), others)
        if self._positive == self._agent or self._positive == self._negative:
            raise ConfigError("options: the positive person needs a cell of its own, got "
                              f"{list(self._cells[self._positive])}")
        if "heading" in opts:
            h = opts["heading"]
            if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or not 0 <= h < 8:
                raise ConfigError(f"options['heading'] must be a direction 0..7, got {h!r}")
            self._heading = int(h)
        else:
            self._heading = int(u3 * N_ACTIONS)
        self._steps = 0
        return self._observe(), self._info("reset")

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < N_ACTIONS:
            raise ConfigError(f"action must be 0..7, got {action!r}")
        old, p, n = self._agent, self._positive, self._negative
        new, self._heading = divmod(self._move[old][self._heading][a], N_ACTIONS)
        self._agent = new
        reached = new == p
        if reached:
            reward = 0.0
        else:
            reward = self._toward if self._d2[new][p] < self._d2[old][p] else self._away
        hit = n is not None and self._cheb[new][n] <= self._radius
        if hit:
            reward += self._hit
        self._steps += 1
        truncated = not reached and self._steps >= self._max_steps
        return (self._observe(), reward, reached, truncated,
                self._info("reached" if reached else "negative" if hit else "step"))

    def render(self) -> str | None:
        if self.render_mode != "ansi":
            return None
        g = self.geometry.grid
        mark = {self._agent: "A", self._positive: "P"}
        if self._negative is not None:
            mark.setdefault(self._negative, "N")
        rows = [" ".join(mark.get(x * g + y, ".") for x in range(g)) for y in reversed(range(g))]
        return "\n".join(rows) + f"\nheading {self._heading} (x 45°)\n"

    # -- helpers -------------------------------------------------------------------------------
    def decode(self, obs: int) -> tuple[int, int, int, int]:
        """``(distance code, angle code, near flag, negative code)`` of an observation."""
        return self.geometry.decode(obs)

    @property
    def configuration(self) -> dict[str, Any]:
        """The underlying state: agent cell and heading, the people's cells (None: no negative)."""
        return {"agent": self._cells[self._agent], "heading": self._heading,
                "positive": self._cells[self._positive],
                "negative": None if self._negative is None else self._cells[self._negative]}

    def _index(self, value: Any, what: str) -> int:
        x, y = _cell(value, self.geometry.grid, f"options[{what!r}]")
        return x * self.geometry.grid + y

    def _observe(self) -> int:
        h, a = self._heading, self._agent
        obs = self._pos_part[h][a][self._positive]
        if self._negative is not None:
            obs += self._neg_part[h][a][self._negative]
        return obs

    def _info(self, event: str) -> dict[str, Any]:
        info = self.configuration
        info["event"] = event
        return info


def _skip(i: int, taken: list[int]) -> int:
    """The ``i``-th cell index that is not in ``taken`` (sorted): a uniform draw among the free
    cells from one uniform number."""
    for t in sorted(taken):
        if i >= t:
            i += 1
    return i
