"""The optimum of the grid, by value iteration on the underlying MDP, and how a policy compares.

The underlying state is the whole configuration the environment hides behind its observation:
agent cell ``a``, heading ``h``, positive person's cell ``p`` and negative person's cell ``n`` (in
the central block). Moves are deterministic, so Bellman's optimality equation (Sutton & Barto
Eq. 4.1, with γ = ``[policy] gamma``)

    V*(s) = max_k [ r(s, k) + γ V*(s'(s, k)) ],      V*(s) = 0 when a = p,

is solved by sweeping it from V = 0 (every reward is <= 0, so 0 is an upper bound and the sweeps
decrease to the optimum; they stop when no value moves by more than 1e-9). The reward splits into
a directional part ``r_d(a, h, k, p)`` and the negative person's ``r_n(a', n)``, so one sweep is a
gather over (a, h) and two broadcasts, never a table of every (s, k).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._env import N_ACTIONS, N_NEGATIVE_CODES, Geometry

__all__ = ["GridMDP", "OptimalSolution", "value_iteration"]


@dataclass
class GridMDP:
    """Transition and reward tables of the underlying MDP (cells indexed ``x * g + y``).

    Attributes
    ----------
    geometry : Geometry
    next_cell, next_heading : ndarray, shape (g², 8, 8)
        ``[a, h, k]``: cell and heading after action k.
    directional : ndarray, shape (g², 8, 8, g²)
        ``[a, h, k, p]``: the directional reward of action k (0 when it reaches p).
    negative : ndarray, shape (g², n_neg)
        ``[a', n]``: the negative person's punishment for ending a step on a'.
    negative_cells : ndarray, shape (n_neg, 2)
    """

    geometry: Geometry
    next_cell: np.ndarray
    next_heading: np.ndarray
    directional: np.ndarray
    negative: np.ndarray
    negative_cells: np.ndarray
    _obs: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def build(cls, geometry: Geometry) -> "GridMDP":
        s = geometry.settings
        g = geometry.grid
        cells = np.array([(x, y) for x in range(g) for y in range(g)])
        n_cells = len(cells)
        next_cell = np.empty((n_cells, N_ACTIONS, N_ACTIONS), dtype=np.int64)
        next_heading = np.empty_like(next_cell)
        for a, (x, y) in enumerate(cells):
            for h in range(N_ACTIONS):
                for k in range(N_ACTIONS):
                    (nx, ny), nh = geometry.move((int(x), int(y)), h, k)
                    next_cell[a, h, k] = nx * g + ny
                    next_heading[a, h, k] = nh
        d2 = ((cells[:, None, :] - cells[None, :, :]) ** 2).sum(-1)         # (cell, cell)
        before = d2[:, None, None, :]                                       # (a, 1, 1, p)
        after = d2[next_cell]                                               # (a, h, k, p)
        directional = -np.where(after < before, float(s.punish_toward), float(s.punish_away))
        directional[next_cell[..., None] == np.arange(n_cells)] = 0.0       # reaching p: 0
        neg_cells = np.array(geometry.negative_cells())
        cheb = np.abs(cells[:, None, :] - neg_cells[None, :, :]).max(-1)    # (a', n)
        negative = -np.where(cheb <= s.negative_radius, float(s.punish_negative), 0.0)
        return cls(geometry, next_cell, next_heading, directional, negative, neg_cells)

    # -- shapes --------------------------------------------------------------------------------
    @property
    def n_cells(self) -> int:
        return self.next_cell.shape[0]

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """``(agent cell, heading, positive cell, negative cell)``."""
        return self.n_cells, N_ACTIONS, self.n_cells, len(self.negative_cells)

    def valid(self) -> np.ndarray:
        """(g², 8, g², n_neg) bool: the positive person off the negative's cell, agent not on p."""
        g = self.geometry.grid
        neg_index = self.negative_cells[:, 0] * g + self.negative_cells[:, 1]
        p_ok = np.arange(self.n_cells)[:, None] != neg_index[None, :]        # (p, n)
        a_ok = np.arange(self.n_cells)[:, None] != np.arange(self.n_cells)[None, :]  # (a, p)
        return np.broadcast_to(a_ok[:, None, :, None] & p_ok[None, None, :, :], self.shape)

    def cell_index(self, cell) -> int:
        return int(cell[0]) * self.geometry.grid + int(cell[1])

    def negative_index(self, cell) -> int:
        hit = np.flatnonzero((self.negative_cells == np.asarray(cell)).all(1))
        if not hit.size:
            raise ValueError(f"{cell} is not a negative person's cell of this grid")
        return int(hit[0])

    # -- Bellman backups -----------------------------------------------------------------------
    def action_value(self, value: np.ndarray, k: int) -> np.ndarray:
        """``r(s, k) + γ V(s')`` for every state, shape :attr:`shape`."""
        gamma = float(self.geometry.settings.gamma)
        nc, nh = self.next_cell[:, :, k], self.next_heading[:, :, k]
        return (self.directional[:, :, k, :, None] + self.negative[nc][:, :, None, :]
                + gamma * value[nc, nh])

    def observations(self) -> np.ndarray:
        """(g², 8, g², n_neg) int: the environment's observation index of every state."""
        if self._obs is not None:
            return self._obs
        geo = self.geometry
        g = geo.grid
        cells = np.array([(x, y) for x in range(g) for y in range(g)])
        off = geo.offset(cells[None, :, 0] - cells[:, None, 0],
                         cells[None, :, 1] - cells[:, None, 1])           # (a, p)
        pos = (geo.dist_code[off][:, None, :] * 8 + geo.angle_code[:, off].transpose(1, 0, 2)) * 2
        ndx = self.negative_cells[None, :, 0] - cells[:, None, 0]          # (a, n)
        ndy = self.negative_cells[None, :, 1] - cells[:, None, 1]
        cheb = np.maximum(np.abs(ndx), np.abs(ndy))
        ang = geo.angle_code[:, geo.offset(ndx, ndy)].transpose(1, 0, 2)   # (a, h, n)
        near, code = geo.negative_code(cheb[:, None, :], ang)
        self._obs = ((pos[:, :, :, None] + near[:, :, None, :]) * N_NEGATIVE_CODES
                     + code[:, :, None, :])
        return self._obs


@dataclass
class OptimalSolution:
    """V* of the grid and the sweeps it took.

    Attributes
    ----------
    mdp : GridMDP
    value : ndarray, shape (g², 8, g², n_neg)
        V*(a, h, p, n); 0 where a = p (and where p = n, not a state).
    sweeps : int
    seconds : float
        Wall time of the sweeps.
    """

    mdp: GridMDP
    value: np.ndarray
    sweeps: int
    seconds: float
    _best: tuple[float, np.ndarray] | None = field(default=None, repr=False)

    def action_values(self) -> np.ndarray:
        """Q*(s, k), shape (8, g², 8, g², n_neg)."""
        return np.stack([self.mdp.action_value(self.value, k) for k in range(N_ACTIONS)])

    def optimal_actions(self, tol: float = 1e-6) -> np.ndarray:
        """(8, g², 8, g², n_neg) bool: action k is optimal in the state (kept after the first
        call: training scores its greedy policy against it at every checkpoint)."""
        if self._best is None or self._best[0] != tol:
            q = self.action_values()
            self._best = (tol, q >= q.max(0, keepdims=True) - tol)
        return self._best[1]

    def start_value(self, configs: np.ndarray) -> np.ndarray:
        """V* of configurations ``(n, 4)`` of (agent cell, heading, positive cell, negative
        index)."""
        c = np.asarray(configs)
        return self.value[c[:, 0], c[:, 1], c[:, 2], c[:, 3]]

    def compare(self, q: np.ndarray, configs: np.ndarray | None = None,
                tol: float = 1e-6) -> dict[str, float]:
        """How the greedy policy of a Q-table ``(n_obs, 8)`` compares with the optimum.

        Returns
        -------
        dict
            ``optimal_action_fraction``: share of the valid non-terminal states (uniform) in
            which the greedy action (``argmax``, first on ties) is optimal; with ``configs``
            ``(n, 4)`` also ``greedy_return``, ``optimal_return`` (sums over those episodes),
            ``return_ratio`` (optimal ÷ greedy: 1 = optimal, the punishments are <= 0),
            ``reached`` (share of episodes that reach the person) and ``negative_hits``.
        """
        mdp = self.mdp
        greedy = np.argmax(np.asarray(q), axis=1)[mdp.observations()]      # (a, h, p, n)
        best = self.optimal_actions(tol)
        takes = np.take_along_axis(best, greedy[None], 0)[0]
        mask = mdp.valid()
        out = {"optimal_action_fraction": float(takes[mask].mean())}
        if configs is not None:
            out.update(self.rollout(greedy, configs))
        return out

    def rollout(self, greedy: np.ndarray, configs: np.ndarray) -> dict[str, float]:
        """Play the per-state actions ``greedy`` (g², 8, g², n_neg) from ``configs`` (n, 4),
        all episodes at once, for at most ``max_steps`` steps (as the environment truncates)."""
        mdp = self.mdp
        c = np.asarray(configs, dtype=np.int64)
        a, h, p, n = (c[:, i].copy() for i in range(4))
        total = np.zeros(len(c))
        done = a == p
        hits = np.zeros(len(c), dtype=np.int64)
        for _ in range(int(mdp.geometry.settings.max_steps)):
            live = ~done
            if not live.any():
                break
            k = greedy[a, h, p, n]
            na, nh = mdp.next_cell[a, h, k], mdp.next_heading[a, h, k]
            pen = mdp.negative[na, n]
            r = mdp.directional[a, h, k, p] + pen
            total += np.where(live, r, 0.0)
            hits += (live & (pen < 0)).astype(np.int64)
            a, h = np.where(live, na, a), np.where(live, nh, h)
            done = a == p
        opt = self.start_value(c)
        g_sum, o_sum = float(total.sum()), float(opt.sum())
        return {"greedy_return": g_sum, "optimal_return": o_sum,
                "return_ratio": _ratio(o_sum, g_sum), "reached": float(done.mean()),
                "negative_hits": int(hits.sum())}


def _ratio(optimal: float, greedy: float) -> float:
    """Optimal ÷ greedy return (both <= 0): 1 when the greedy policy is optimal, less when it is
    punished more; 1 when neither is punished at all."""
    if greedy == 0.0:
        return 1.0 if optimal == 0.0 else float("inf")
    return optimal / greedy


def value_iteration(geometry: Geometry, *, tol: float = 1e-9,
                    max_sweeps: int | None = None) -> OptimalSolution:
    """V* of the grid by value iteration (module docstring).

    Parameters
    ----------
    geometry : Geometry
        The environment's tables (its settings give the rewards and γ).
    tol : float
        Stop when no value changes by more than this.
    max_sweeps : int, optional
        Default: 4 x the number of cells (an optimal path is far shorter).
    """
    t0 = time.perf_counter()
    mdp = GridMDP.build(geometry)
    # a = p ends the episode; p = n is no state at all (the people never share a cell), held at
    # 0 so that it does not keep the sweeps going
    terminal = ~mdp.valid()
    value = np.zeros(mdp.shape)
    limit = max_sweeps if max_sweeps is not None else 4 * mdp.n_cells
    sweeps = 0
    for sweeps in range(1, limit + 1):
        new = mdp.action_value(value, 0)
        for k in range(1, N_ACTIONS):
            np.maximum(new, mdp.action_value(value, k), out=new)
        new[terminal] = 0.0
        delta = float(np.abs(new - value).max())
        value = new
        if delta <= tol:
            break
    return OptimalSolution(mdp, value, sweeps, time.perf_counter() - t0)
