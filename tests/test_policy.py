"""`emoreact policy`: seed 003's approach/avoid grid, Q-learning against value iteration, the CLI,
and the mobile base's plan for react (issue 13, part 2)."""

from __future__ import annotations

import heapq
import math
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import artefact_differences, read_artefact
from emoreact.pipeline.errors import ConfigError, InputError
from emoreact.pipeline.policy import (ApproachAvoidEnv, Geometry, PolicySettings, load_policy,
                                      plan_base, run_greedy, train_policy, value_iteration)
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.streams import stream


def _env(**kw) -> ApproachAvoidEnv:
    return ApproachAvoidEnv(PolicySettings(**kw))


def _place(env, agent, heading, positive, negative=(4, 4)):
    obs, info = env.reset(options={"agent": agent, "heading": heading, "positive": positive,
                                   "negative": negative})
    return obs


@pytest.fixture(scope="module")
def trained():
    """The default [policy] run (50,000 episodes; a few seconds), scored once at the end."""
    return train_policy(settings=PolicySettings(eval_every=0), rng=stream(0, "policy.train"))


# ------------------------------------------------------------------------------- environment


def test_env_follows_the_gymnasium_api():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no spec" notes: the env is used without gym.make
        for frame in ("heading", "grid", "literal"):
            check_env(_env(angle_frame=frame), skip_render_check=True)
        check_env(ApproachAvoidEnv(PolicySettings(), render_mode="ansi"))
    env = _env()
    assert env.observation_space.n == env.geometry.n_observations == 12 * 8 * 2 * 9
    assert env.action_space.n == 8


def test_rewards_are_the_seeds_punishments_on_hand_built_steps():
    env = _env()  # heading frame: action k turns by k x 45° and steps
    _place(env, (0, 0), 0, (3, 0))
    _, r, term, trunc, info = env.step(0)                   # ahead, towards the person
    assert (r, term, trunc, info["agent"]) == (-1.0, False, False, (1, 0))
    _place(env, (2, 2), 0, (5, 2))
    _, r, _, _, info = env.step(4)                          # turn back: away from the person
    assert (r, info["agent"], info["heading"]) == (-2.0, (1, 2), 4)
    _place(env, (0, 0), 0, (1, 0))
    _, r, _, _, info = env.step(1)                          # ahead-left: distance stays 1
    assert (r, info["agent"]) == (-2.0, (1, 1))
    _place(env, (0, 0), 4, (3, 0))
    _, r, _, _, info = env.step(0)                          # into the wall: stays, punished
    assert (r, info["agent"], info["heading"]) == (-2.0, (0, 0), 4)
    _place(env, (2, 0), 0, (3, 0))
    _, r, term, _, info = env.step(0)                       # reaching the person: 0, the end
    assert (r, term, info["event"]) == (0.0, True, "reached")
    _place(env, (2, 4), 0, (7, 4), negative=(3, 4))
    _, r, term, _, info = env.step(0)                       # onto the negative person
    assert (r, term, info["event"]) == (-101.0, False, "negative")
    _place(env, (1, 4), 0, (7, 4), negative=(3, 4))
    assert env.step(0)[1] == -1.0                           # next to it: radius 0 allows it
    near = _env(negative_radius=1)
    _place(near, (1, 4), 0, (7, 4), negative=(3, 4))
    assert near.step(0)[1] == -101.0                        # radius 1 punishes the 8 neighbours
    short = _env(max_steps=3)
    _place(short, (0, 0), 4, (8, 8))
    assert [short.step(0)[3] for _ in range(3)] == [False, False, True]


def test_state_codes_follow_the_seeds_definitions():
    env = _env()
    geo = env.geometry
    assert list(geo.distances) == list(range(12))           # round(sqrt(x² + y²)), 0..11 on 9x9
    exact = Geometry.from_settings(PolicySettings(distance_code="exact"))
    assert len(exact.distances) == 42 and exact.distances[-1] == pytest.approx(math.sqrt(128))

    def code(agent, heading, positive, negative=(4, 4), e=env):
        return e.decode(_place(e, agent, heading, positive, negative))

    # Table 3 in the robot's frame: 0 ahead, counter-clockwise in 45° steps
    assert code((4, 4), 0, (7, 4))[:2] == (3, 0)
    assert code((4, 4), 0, (7, 7))[:2] == (4, 1)            # 45° to the left, sqrt(18) -> 4
    assert code((4, 4), 0, (4, 7))[1] == 2
    assert code((4, 4), 0, (1, 4))[1] == 4                  # behind
    assert code((4, 4), 0, (4, 1))[1] == 6                  # to the right
    assert code((4, 4), 2, (4, 7))[1] == 0                  # facing +y, the person ahead
    assert code((4, 4), 2, (7, 4))[1] == 6
    grid = _env(angle_frame="grid")                         # the absolute bearing instead
    assert code((4, 4), 2, (4, 7), e=grid)[1] == code((4, 4), 5, (4, 7), e=grid)[1] == 2
    floor = _env(angle_bins="floor")
    assert code((0, 0), 0, (2, 1))[1] == 1 and code((0, 0), 0, (2, 1), e=floor)[1] == 0
    assert code((0, 0), 0, (3, 1))[1] == code((0, 0), 0, (3, 1), e=floor)[1] == 0
    # the negative person: seen within one cell, its angle coded the same way, 8 = on its cell
    assert code((2, 4), 0, (8, 8), negative=(3, 4))[2:] == (1, 0)
    assert code((2, 4), 0, (8, 8), negative=(3, 5))[2:] == (1, 1)
    assert code((2, 4), 2, (8, 8), negative=(3, 4))[2:] == (1, 6)
    assert code((1, 4), 0, (8, 8), negative=(3, 4))[2:] == (0, 0)   # two cells: not seen
    assert code((3, 4), 0, (8, 8), negative=(3, 4))[2:] == (1, 8)
    assert code((1, 4), 0, (8, 8), negative=(3, 4), e=_env(negative_sight=2))[2:] == (1, 0)
    # the table-driven observation is Geometry's own definition
    rng = np.random.default_rng(3)
    for _ in range(300):
        a, p = tuple(rng.integers(0, 9, 2)), tuple(rng.integers(0, 9, 2))
        n, h = geo.negative_cells()[int(rng.integers(9))], int(rng.integers(8))
        if p in (a, n):
            continue
        assert _place(env, a, h, p, n) == geo.observe(a, h, p, n)


def test_reset_draws_the_person_anew_and_is_reproducible():
    env = _env()
    first = [env.reset(seed=7)[1]["positive"]] + [env.reset()[1]["positive"] for _ in range(50)]
    again = [env.reset(seed=7)[1]["positive"]] + [env.reset()[1]["positive"] for _ in range(50)]
    assert first == again and len(set(first)) > 20
    infos = [env.reset()[1] for _ in range(200)]
    assert all(i["agent"] == (0, 0) for i in infos)          # agent_start: the person moves
    assert all(i["negative"] in env.geometry.negative_cells() for i in infos)
    assert all(i["positive"] not in (i["agent"], i["negative"]) for i in infos)
    with pytest.raises(ConfigError, match="cell of its own"):
        env.reset(options={"agent": (1, 1), "positive": (1, 1)})


# ------------------------------------------------------------------------ value iteration


def _dijkstra(geo: Geometry, agent, heading, positive, negative) -> float:
    """The cheapest punishment to the person, by Dijkstra on (cell, heading)."""
    best = {(agent, heading): 0.0}
    todo = [(0.0, agent, heading)]
    while todo:
        cost, a, h = heapq.heappop(todo)
        if a == positive:
            return -cost
        if cost > best.get((a, h), np.inf):
            continue
        for k in range(8):
            b, nh = geo.move(a, h, k)
            r, _, _ = geo.reward(a, b, positive, negative)
            if cost - r < best.get((b, nh), np.inf):
                best[b, nh] = cost - r
                heapq.heappush(todo, (cost - r, b, nh))
    raise AssertionError("unreachable")


def test_value_iteration_is_the_optimum():
    geo = Geometry.from_settings(PolicySettings())
    sol = value_iteration(geo)
    mdp = sol.mdp

    def v(agent, heading, positive, negative):
        return sol.value[mdp.cell_index(agent), heading, mdp.cell_index(positive),
                         mdp.negative_index(negative)]

    assert v((0, 0), 0, (3, 0), (4, 4)) == -2.0             # two steps of -1, then 0
    assert v((0, 0), 4, (3, 0), (4, 4)) == -2.0             # "back" turns and steps in one
    assert v((2, 4), 0, (6, 4), (4, 4)) == -3.0             # around the negative at no cost
    q = sol.action_values()[:, mdp.cell_index((0, 0)), 4, mdp.cell_index((3, 0)),
                            mdp.negative_index((4, 4))]
    assert set(np.flatnonzero(q == q.max())) == {4, 5}     # turn back (+x) or back-right (NE)
    rng = np.random.default_rng(1)
    for _ in range(25):
        a, p = tuple(map(int, rng.integers(0, 9, 2))), tuple(map(int, rng.integers(0, 9, 2)))
        n, h = geo.negative_cells()[int(rng.integers(9))], int(rng.integers(8))
        if p in (a, n):
            continue
        assert v(a, h, p, n) == pytest.approx(_dijkstra(geo, a, h, p, n))


def test_greedy_rollout_on_the_tables_is_the_environments():
    s = PolicySettings(max_steps=20)
    env = ApproachAvoidEnv(s)
    sol = value_iteration(env.geometry)
    env.np_random = np.random.default_rng(2)
    from emoreact.pipeline.policy._train import _configs

    configs = _configs(env, 300)
    q = np.random.default_rng(4).normal(size=(env.geometry.n_observations, 8))
    returns, _ = run_greedy(env, q, configs)
    m = sol.compare(q, configs)
    assert m["greedy_return"] == pytest.approx(returns.sum())
    assert m["optimal_return"] == pytest.approx(sol.start_value(configs).sum())
    assert m["return_ratio"] < 0.5                          # a random table is far off
    # the optimal policy itself, written as a table over states, scores 1
    best = np.argmax(sol.action_values(), axis=0)
    assert sol.rollout(best, configs)["return_ratio"] == pytest.approx(1.0)


# ----------------------------------------------------------------------------- Q-learning


def test_q_learning_reaches_the_optimum_in_seconds(trained):
    m = trained.metrics
    assert m["return_ratio"] >= 0.99, m                     # the goal, test episodes
    assert m["optimal_action_fraction"] >= 0.98, m
    assert m["reached"] == 1.0 and m["negative_hits"] == 0, m
    s = trained.settings
    assert len(trained.punishment) == s.episodes and s.n_test == 10000
    # the learning curve: early episodes are random walks, the test ones near the optimum
    assert trained.punishment[:1000].mean() > 10 * trained.punishment[s.n_train:].mean()
    assert trained.punishment[s.n_train:].sum() == pytest.approx(-trained.test_greedy.sum())
    assert trained.test_greedy.sum() <= trained.test_optimal.sum()


def test_same_seed_same_table_other_seed_differs():
    s = PolicySettings(episodes=2000, eval_every=500)
    a = train_policy(settings=s, rng=stream(0, "policy.train"))
    b = train_policy(settings=s, rng=stream(0, "policy.train"))
    c = train_policy(settings=s, rng=stream(1, "policy.train"))
    assert np.array_equal(a.q, b.q) and np.array_equal(a.punishment, b.punishment)
    assert np.array_equal(a.curve["return_ratio"], b.curve["return_ratio"])
    assert not np.array_equal(a.q, c.q)


def test_settings_are_checked_in_one_place():
    for bad, match in [({"episodes": 5}, "episodes"), ({"alpha": 0.0}, "alpha"),
                       ({"gamma": 1.5}, "gamma"), ({"epsilon_end": 0.5, "epsilon_start": 0.2},
                                                    "epsilon"),
                       ({"punish_toward": 3.0}, "punish_toward <= punish_away"),
                       ({"angle_frame": "polar"}, "angle_frame"),
                       ({"agent_start": [9, 0]}, "agent_start"),
                       ({"grid_size": 40}, "grid_size"), ({"neutral_band": [4.0, 3.0]},
                                                          "neutral_band"),
                       ({"q_init": "random"}, "q_init")]:
        with pytest.raises(ConfigError, match=match):
            PolicySettings(**bad)
    s = PolicySettings(neutral_band=[2.0, 4.0])
    assert "neutral_band" not in s.stored_config()["policy"]    # react's keys never stale it


# ------------------------------------------------------------------------------------- CLI


def _cli(*args):
    res = CliRunner().invoke(cli, [str(a) for a in args])
    return res.exit_code, res.stdout, res.stderr


def test_cli_writes_policy_h5_and_a_rerun_skips(tmp_path):
    out = tmp_path / "a"
    code, stdout, err = _cli("--out", out, "policy", "train", "--episodes", 2000)
    assert code == 0, err
    path = ARTEFACTS["policy"].path(out)
    assert path.is_file() and (out / "plots" / "policy_curve.png").is_file()
    assert "of optimal" in stdout and len(stdout.strip().splitlines()) == 1
    art = read_artefact(path, ARTEFACTS["policy"])
    assert art["q"].shape == (12 * 8 * 2 * 9, 8) and art.seed == 0
    assert art["learning/punishment"].shape == (2000,)
    assert art["optimal/value"].shape == (81, 8, 81, 9)
    assert set(art.attrs["metrics"]) >= {"return_ratio", "optimal_action_fraction"}
    assert "episodes = 2000" in art.config
    policy = load_policy(path)
    assert np.array_equal(policy.q, art["q"]) and policy.settings.episodes == 2000
    before = path.stat().st_mtime_ns
    code, stdout, _ = _cli("--out", out, "policy", "train", "--episodes", 2000)
    assert code == 0 and "up to date" in stdout and path.stat().st_mtime_ns == before
    # same seed, another folder: the same artefact bit for bit, wall-clock fields aside
    assert _cli("--out", tmp_path / "b", "policy", "train", "--episodes", 2000)[0] == 0
    assert artefact_differences(path, ARTEFACTS["policy"].path(tmp_path / "b")) == []


@pytest.mark.parametrize("args, config, message", [
    (["--episodes", "5"], "", "[policy] episodes must be 10 <= value"),
    ([], "[policy]\nalpha = 2.0\n", "[policy] alpha"),
    ([], "[policy]\nagent_start = [0, 12]\n", "agent_start"),
    ([], "[policy]\nno_such_key = 1\n", "unknown config key"),
])
def test_bad_settings_are_one_line_and_write_nothing(tmp_path, args, config, message):
    out = tmp_path / "out"
    extra = []
    if config:
        cfg = tmp_path / "bad.toml"
        cfg.write_text(config)
        extra = ["--config", cfg]
    code, stdout, err = _cli(*extra, "--out", out, "policy", "train", *args)
    assert code == 1 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("emoreact: error:") and message in lines[0]
    assert not out.exists()


# ------------------------------------------------------------------------ the base's plan


def _plan(trained, level, face_x=0.0, n=120, fps=10.0, **kw):
    lv = np.full(n, level, dtype=float)
    fx = np.full(n, face_x, dtype=float)
    return plan_base(lv, fx, policy=trained.policy, settings=PolicySettings(**kw), fps=fps)


def test_plan_approaches_a_positive_person(trained):
    plan = _plan(trained, 4.5)
    assert set(plan.intent) == {"approach"} and len(plan) == 120
    person = tuple(plan.person_xy[0].astype(int))
    assert person == (4, 6)                                 # centred face, 3 rows ahead
    end = plan.robot_xy[-1]
    assert max(abs(end[0] - person[0]), abs(end[1] - person[1])) == 1    # stops next to it
    gap = np.abs(plan.robot_xy - plan.person_xy).max(axis=1)
    assert np.all(np.diff(gap) <= 1e-6)                     # never backs off
    assert plan.action[0] >= 0 and plan.action[-1] == -1    # moved, then holds
    # one cell per plan_step_s (1 s = 10 frames): on a cell at the end of each step
    assert np.array_equal(plan.robot_xy[9], np.round(plan.robot_xy[9]))
    assert np.abs(plan.robot_xy[9] - np.array([4, 3])).max() == 1
    assert np.all(np.abs(np.diff(plan.robot_xy, axis=0)) <= 0.1 + 1e-6)
    right = _plan(trained, 4.5, face_x=1.0)
    assert tuple(right.person_xy[0].astype(int)) == (8, 6) and right.robot_xy[-1][0] > 4


def test_plan_backs_away_from_a_negative_person_and_holds_otherwise(trained):
    plan = _plan(trained, 1.5)
    assert set(plan.intent) == {"avoid"}
    person = plan.person_xy[0]
    gap = np.abs(plan.robot_xy - person).max(axis=1)
    assert gap[-1] >= 5 and np.all(np.diff(gap) >= -1e-6)   # retreats, never closer
    hold = _plan(trained, 3.0)
    assert set(hold.intent) == {"hold"} and np.all(hold.action == -1)
    assert np.all(hold.robot_xy == np.array([4, 3]))
    lv = np.full(60, 4.5)
    fx = np.full(60, np.nan)
    fx[:20] = 0.0
    lost = plan_base(lv, fx, policy=trained.policy, settings=PolicySettings(), fps=10.0)
    assert set(lost.intent[20:]) == {"hold"} and np.isnan(lost.person_xy[20:]).all()
    # a face half as wide: the person stands twice as far (6 rows, kept on the grid)
    far = plan_base(np.full(5, 3.0), np.zeros(5), face_width=np.full(5, 0.125),
                    policy=trained.policy, settings=PolicySettings(), fps=10.0)
    assert tuple(far.person_xy[0].astype(int)) == (4, 8)
    arrays = plan.arrays()
    assert sorted(arrays) == ["base/action", "base/goal_xy", "base/heading", "base/intent",
                              "base/person_xy", "base/robot_xy"]
    assert all(len(v) == 120 for v in arrays.values()) and arrays["base/action"].dtype == np.int8
    assert "avoid 120" in plan.summary()


def test_plan_refuses_bad_traces(trained):
    s = PolicySettings()
    with pytest.raises(InputError, match="face_x must have shape"):
        plan_base(np.full(5, 3.0), np.zeros(4), policy=trained.policy, settings=s, fps=10)
    with pytest.raises(InputError, match=r"face_x must lie in \[-1.0, 1.0\]"):
        plan_base(np.full(5, 3.0), np.full(5, 2.0), policy=trained.policy, settings=s, fps=10)
    with pytest.raises(InputError, match="level holds inf"):
        plan_base(np.full(5, np.inf), np.zeros(5), policy=trained.policy, settings=s, fps=10)
    with pytest.raises(InputError, match="level must have shape"):
        plan_base(np.full((5, 2), 3.0), np.zeros(5), policy=trained.policy, settings=s, fps=10)
    with pytest.raises(ConfigError, match="fps"):
        plan_base(np.full(5, 3.0), np.zeros(5), policy=trained.policy, settings=s, fps=0)
