"""XIN-REN stage (issue 5): simulator, energy FK, smooth IK, indicators and the CLI."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
import scipy.linalg
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import VOLATILE_ARRAYS, read_artefact, write_artefact
from emoreact.pipeline.config import load_config
from emoreact.pipeline.errors import ArtefactError, ConfigError, InputError
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.streams import stream
from emoreact.pipeline.xinren import (FK_KINDS, NOSE_TIP, FaceRobotSimulator, FKModel,
                                      FKModelSet, SimulatorSettings, XinrenSamples,
                                      XinrenSettings, align_to, collect_samples,
                                      evaluate_imitation, fit_fk, fit_fk_model, fit_jaeckel,
                                      fitted_settings, imitate, load_fk, neutral_shape,
                                      predictor_weights, retarget_68_to_48, similarity_metrics,
                                      solve_ik)
from emoreact.pipeline.xinren._fk import _monomials
from emoreact.pipeline.xinren._ik import ik_objective
from emoreact.pipeline.xinren._regress import least_squares


@pytest.fixture(scope="module")
def samples():
    return collect_samples(settings=XinrenSettings(samples=3000), rng=np.random.default_rng(3))


@pytest.fixture(scope="module")
def models(samples):
    s = samples
    st = XinrenSettings(bp_hidden=12, bp_components=10, bp_max_iter=60)
    return {k: fit_fk_model(k, s.servo, s.shape, s.s0, s.c0, rng=np.random.default_rng(1),
                            settings=st) for k in FK_KINDS}


# ------------------------------------------------------------------------------------ settings


def test_settings_defaults_are_default_toml():
    toml = load_config()["xinren"]
    assert XinrenSettings().as_config() == toml
    assert SimulatorSettings().as_config() == toml["simulator"]
    # int stays int and float stays float: the stored config text must not change
    got = XinrenSettings().as_config()
    assert {k: type(v) for k, v in got.items()} == {k: type(v) for k, v in toml.items()}
    assert XinrenSettings.from_config(toml) == XinrenSettings()


@pytest.mark.parametrize("changes, words", [
    ({"g": 1.5}, "g must lie in [0, 1]"),
    ({"samples": 0}, "--samples"),
    ({"samples": 10.5}, "integer"),
    ({"partitions": 1}, "partitions"),
    ({"n_train": 100}, "n_train"),
    ({"window": 2, "poly_degree": 3}, "window d >= poly_degree P + 1"),
    ({"solver": "magic"}, "solver must be one of gn, lbfgsb, penalty"),
    ({"gamma": 0.0}, "gamma"),
    ({"bp_components": 97}, "bp_components"),
    ({"lstsq_rcond": 0.0}, "lstsq_rcond"),
    ({"lstsq_rcond": 1.0}, "lstsq_rcond"),
    ({"g_sweep": [0.0, 1.2]}, "g_sweep"),
    ({"g_sweep": []}, "g_sweep"),
    ({"b_s": 0.0}, "b_s"),
    ({"imitate_fps": -1.0}, "imitate_fps"),
    ({"simulator": {"head_ar": 1.0}}, "head_ar"),
    ({"simulator": {"rest": [0, 30, 170, 128, 128, 20, 60]}}, "strictly in (0, 255)"),
    ({"simulator": {"kappa": [1.0] * 6}}, "expected 7 finite numbers"),
])
def test_out_of_range_settings_are_refused(changes, words):
    with pytest.raises(ConfigError) as err:
        XinrenSettings(**changes)
    assert words in str(err.value)
    with pytest.raises(ConfigError):  # the same check for a config dict and for replace()
        XinrenSettings.from_config(changes)
    with pytest.raises(ConfigError):
        XinrenSettings().replace(**changes)


def test_unknown_keys_are_refused():
    with pytest.raises(ConfigError, match="unknown config key.*'nope'.*xinren"):
        XinrenSettings.from_config({"nope": 1})
    with pytest.raises(ConfigError, match=r"'nope'.*\[xinren.simulator\]"):
        XinrenSettings.from_config({"simulator": {"nope": 1}})


def test_simulator_record_round_trips_as_floats():
    sim = SimulatorSettings(rest=(100, 30, 170, 128, 128, 20, 60), coupling=2)
    rec = sim.record()
    assert rec["rest"][0] == 100.0 and isinstance(rec["rest"][0], float)
    assert isinstance(rec["coupling"], float)
    back = SimulatorSettings.from_config(rec)
    # the simulator behaves the same whether C0 was given as ints or as the stored floats
    a = FaceRobotSimulator(sim, np.random.default_rng(0)).run(np.full((3, 7), 200.0), 0.1)
    b = FaceRobotSimulator(back, np.random.default_rng(0)).run(np.full((3, 7), 200.0), 0.1)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def _energy_world(rng, k=2000):
    """Shapes generated exactly by Eq. (3)+(8) with a known A (px^2 per scaled energy)."""
    s0 = neutral_shape()
    c0 = np.array([128, 30, 170, 128, 128, 20, 60], float)
    a = rng.normal(0, 30.0, (96, 7)) * (rng.random((96, 7)) < 0.4)
    c = rng.integers(0, 256, (k, 7)).astype(float)
    x = (c - c0) / 255.0
    z = (x * np.abs(x)) @ a.T
    s = s0 + (np.sign(z) * np.sqrt(np.abs(z))).reshape(k, 48, 2)
    return a, c, s, s0, c0


def test_energy_fit_recovers_A_in_an_exact_energy_world():
    a, c, s, s0, c0 = _energy_world(np.random.default_rng(0))
    fk = fit_fk_model("energy", c, s, s0, c0)
    np.testing.assert_allclose(fk.params["A"], a, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(fk.A_paper, a / 255.0**2, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(fk.predict(c[:50]), s[:50], atol=1e-3)
    # the linear comparator cannot represent this world exactly
    lin = fit_fk_model("linear", c, s, s0, c0)
    assert np.abs(lin.predict(c[:200]) - s[:200]).max() > 0.1


# ------------------------------------------------------------------- well-posed regressions

#: no term of a fitted model may reach this many times the largest target it was fitted to: a
#: term that large only cancels against others, the signature of an ill-posed fit (the Jaeckel
#: map fitted by plain least squares had terms 1e3-1e4 times the servo range)
TERM_BOUND = 100.0


def _largest_term(coef, x, y):
    """max over (input j, output k) of |coef_jk| max_n |x_nj|, relative to max |y|."""
    return float((np.abs(coef) * np.abs(x).max(axis=0)[:, None]).max() / np.abs(y).max())


def _designs(samples, models):
    """(name, coefficients, design, targets) of every regression of the study."""
    c, s, s0, c0 = samples.fit_arrays()
    x = (c - c0) / 255.0
    ds = s.reshape(len(s), -1) - s0.reshape(-1)
    bp = models["bp"].params
    h = np.tanh(x @ bp["W1"] + bp["b1"])
    return [
        ("energy", models["energy"].params["A"].T, x * np.abs(x), ds * np.abs(ds)),
        ("linear", models["linear"].params["W"], np.c_[np.ones(len(x)), x], ds),
        ("cubic", models["cubic"].params["W"], _monomials(x), ds),
        ("bp", np.r_[bp["W2"], bp["b2"][None]], np.c_[h, np.ones(len(h))],
         (ds - ds.mean(axis=0)) @ bp["comps"].T),
        ("jaeckel", fit_jaeckel(c, s, s0).coef, np.c_[np.ones(len(ds)), ds], c),
    ]


def test_every_regression_is_well_posed_and_its_terms_bounded(samples, models):
    for name, coef, x, y in _designs(samples, models):
        assert _largest_term(coef, x, y) < TERM_BOUND, name
    for kind, fk in models.items():
        assert 1.0 <= fk.fit["condition"] < 1e3, kind
    # the Jaeckel design: the nose tip (rows 1 + 2 * NOSE_TIP + (0, 1)) is the alignment's fixed
    # point, constant, and the alignment's rotation leaves one exactly collinear direction
    c, s, s0, _ = samples.fit_arrays()
    jk = fit_jaeckel(c, s, s0)
    assert jk.dropped == (1 + 2 * NOSE_TIP, 2 + 2 * NOSE_TIP)
    assert np.all(jk.coef[list(jk.dropped)] == 0.0)
    assert jk.rank == 97 - 2 - 1 and jk.condition < 1e3 and jk.design_condition > 1e12
    # the bound catches the plain least-squares fit this replaced
    ds = s.reshape(len(s), -1) - s0.reshape(-1)
    design = np.c_[np.ones(len(ds)), ds]
    plain = scipy.linalg.lstsq(design, c, lapack_driver="gelsd")[0]
    assert _largest_term(plain, design, c) > TERM_BOUND
    # and the cut costs (almost) nothing the data determine: the servos are fitted as well
    rms = lambda w: np.sqrt(np.mean((design @ w - c) ** 2))  # noqa: E731
    assert rms(plain) <= rms(jk.coef) < 1.01 * rms(plain)


def test_least_squares_drops_constant_inputs_and_cuts_collinear_ones():
    rng = np.random.default_rng(0)
    x = np.c_[np.ones(300), rng.normal(size=(300, 3))]
    y = x @ rng.normal(size=(4, 2)) + rng.normal(0, 0.01, (300, 2))
    good = least_squares(x, y, rcond=1e-6, intercept=0)
    # a well-posed design is solved exactly as plain gelsd solves it, bit for bit
    assert good.coef.tobytes() == scipy.linalg.lstsq(x, y, lapack_driver="gelsd",
                                                     check_finite=False)[0].tobytes()
    assert good.dropped == () and good.rank == 4
    assert good.condition == pytest.approx(np.linalg.cond(x)) == good.design_condition
    # a constant column and an exact copy of another
    bad = np.c_[x, np.full(300, 0.25), x[:, 1] * 2.0]
    fit = least_squares(bad, y, rcond=1e-6, intercept=0)
    assert fit.dropped == (4,) and fit.coef[4].tolist() == [0.0, 0.0] and fit.rank == 4
    assert fit.condition < 10 and fit.design_condition > 1e12
    np.testing.assert_allclose(bad @ fit.coef, x @ good.coef, atol=1e-9)
    # minimum norm: the two copies share the weight instead of cancelling huge ones
    assert np.abs(fit.coef).max() < 2 * np.abs(good.coef).max()
    assert fit.record()["dropped"] == [4] and fit.record()["inputs"] == 6
    with pytest.raises(InputError, match="every input is constant"):
        least_squares(np.ones((10, 2)), y[:10], rcond=1e-6)
    with pytest.raises(InputError, match="samples for"):
        least_squares(x[:3], y[:3], rcond=1e-6)


@pytest.mark.parametrize("kind", FK_KINDS)
def test_fk_jacobian_matches_finite_differences(models, kind):
    fk = models[kind]
    rng = np.random.default_rng(5)
    for c in rng.uniform(5, 250, (3, 7)):
        _, jac = fk.value_and_jacobian(c)
        h = 1e-4
        fd = np.stack([(fk.predict_flat(c + h * e)[0] - fk.predict_flat(c - h * e)[0]) / (2 * h)
                       for e in np.eye(7)], axis=1)
        np.testing.assert_allclose(jac, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
    # batched and single evaluation agree
    cs = rng.uniform(5, 250, (4, 7))
    vb, jb = fk.value_and_jacobian(cs)
    v1, j1 = fk.value_and_jacobian(cs[2])
    np.testing.assert_allclose(vb[2], v1)
    np.testing.assert_allclose(jb[2], j1)


def test_ik_gradient_matches_finite_differences(models, samples):
    fk = models["energy"]
    target = samples.shape[7].reshape(-1).astype(float)
    phi = samples.servo[8].astype(float)
    for g in (0.0, 0.6, 1.0):
        c = np.array([100.0, 60.0, 150.0, 140.0, 90.0, 70.0, 120.0])
        _, grad = ik_objective(fk, c, target, phi, g, 1.0, 5.0)
        h = 1e-4
        fd = np.array([(ik_objective(fk, c + h * e, target, phi, g, 1.0, 5.0)[0]
                        - ik_objective(fk, c - h * e, target, phi, g, 1.0, 5.0)[0]) / (2 * h)
                       for e in np.eye(7)])
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6)


def test_fk_models_fit_the_simulator_better_than_doing_nothing(models, samples):
    s = samples
    rest_err = np.linalg.norm(s.shape[-300:] - s.s0, axis=-1).mean()
    for kind, fk in models.items():
        err = np.linalg.norm(fk.predict(s.servo[-300:]) - s.shape[-300:], axis=-1).mean()
        assert err < 0.6 * rest_err, kind
        assert err > 0.3  # about a pixel of tracking noise cannot be fitted away


def test_ik_recovers_servos_from_noise_free_fk_shapes(models):
    fk = models["cubic"]
    c_true = np.array([150.0, 120.0, 140.0, 100.0, 150.0, 90.0, 160.0])
    target = fk.predict(c_true)
    for solver in ("gn", "lbfgsb"):
        c, _ = solve_ik(fk, target, None, 1.0, fk.c0, XinrenSettings(solver=solver))
        np.testing.assert_allclose(c, c_true, atol=1.0)


@pytest.mark.parametrize("solver", ["gn", "lbfgsb", "penalty"])
def test_servos_stay_in_range_for_unreachable_targets(models, solver):
    fk = models["energy"]
    s0 = fk.s0
    t = np.arange(14)[:, None, None]
    targets = s0[None] + np.where(np.arange(48)[None, :, None] % 2, 60.0, -60.0) * np.sin(t / 3.0)
    out = imitate(fk, targets, XinrenSettings(solver=solver, window=4, max_inner=300))
    assert out.shape == (14, 7)
    assert np.all(out >= 0.0) and np.all(out <= 255.0)
    assert np.any(out == 0.0) or np.any(out == 255.0)  # the bounds are actually reached


def test_penalty_and_default_solver_agree_on_a_feasible_frame(models):
    fk = models["energy"]
    c_true = np.array([150.0, 110.0, 150.0, 120.0, 140.0, 80.0, 140.0])
    target = fk.predict(c_true)
    phi = c_true + 3.0
    a, _ = solve_ik(fk, target, phi, 0.6, phi, XinrenSettings(solver="gn"))
    b, _ = solve_ik(fk, target, phi, 0.6, phi, XinrenSettings(solver="penalty"))
    assert np.abs(a - b).max() < 1.5
    assert np.abs(a - c_true).max() < 4.0


def test_predictor_extrapolates_polynomials_exactly():
    for p in (0, 1, 2):
        w = predictor_weights(10, p)
        coef = np.arange(1, p + 2, dtype=float)
        hist = np.array([sum(c * (-k) ** i for i, c in enumerate(coef)) for k in range(1, 11)])
        assert w @ hist == pytest.approx(coef[0], abs=1e-9)
    with pytest.raises(ConfigError):
        predictor_weights(2, 2)


def test_alignment_removes_similarity_motion_and_fixes_the_nose():
    s0 = neutral_shape()
    th = np.deg2rad(3.0)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    moved = 1.04 * (s0 - 50) @ rot.T + 50 + np.array([2.0, -1.5])
    back = align_to(moved[None], s0, NOSE_TIP)[0]
    np.testing.assert_allclose(back, s0, atol=1e-9)
    noisy = moved + np.random.default_rng(0).normal(0, 0.5, moved.shape)
    np.testing.assert_allclose(align_to(noisy, s0, NOSE_TIP)[NOSE_TIP], s0[NOSE_TIP], atol=1e-12)


def test_simulator_is_nonlinear_coupled_and_hysteretic():
    p = SimulatorSettings(noise_px=0.0, head_rot_deg=0.0, head_scale=0.0, head_shift_px=0.0)
    sim = FaceRobotSimulator(p, np.random.default_rng(0))
    rest = sim.rest
    np.testing.assert_allclose(sim.geometry(rest), neutral_shape(), atol=1e-4)

    def shape(**kw):
        c = rest.copy()
        for j, v in kw.items():
            c[int(j[1:])] = v
        return sim.geometry(c)
    half = shape(c5=rest[5] + 100) - neutral_shape()
    full = shape(c5=rest[5] + 200) - neutral_shape()
    assert np.abs(full[42, 1]) < 1.95 * np.abs(half[42, 1])  # saturating mouth opening
    assert np.abs(half[8, 1]) > 1.0  # mouth opening drags the jaw
    both = shape(c1=255, c6=255) - neutral_shape()
    sep = (shape(c1=255) - neutral_shape()) + (shape(c6=255) - neutral_shape())
    assert np.abs(both[3] - sep[3]).max() > 0.5  # cheek x corner interaction
    sim.reset()
    up = sim.drive(np.array([rest + 40, rest]), 0.1)[-1]
    sim.reset()
    down = sim.drive(np.array([rest - 40, rest]), 0.1)[-1]
    assert np.all(up > down)  # backlash: where it stops depends on where it came from


def test_collection_and_imitation_are_deterministic(models):
    st = XinrenSettings(samples=200)
    a = collect_samples(settings=st, rng=np.random.default_rng(11))
    b = collect_samples(settings=st, rng=np.random.default_rng(11))
    for k in ("servo", "shape", "s0", "c0", "effective", "raw", "true"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    assert a.servo.shape == (200, 7) and a.shape.shape == (200, 48, 2)
    c = collect_samples(settings=st, rng=np.random.default_rng(12))
    assert not np.array_equal(a.shape, c.shape)
    fk = models["energy"]
    tg = a.shape[:15]
    np.testing.assert_array_equal(imitate(fk, tg), imitate(fk, tg))
    # the settings matter: g = 0 follows the predictor, g = 1 the shapes alone
    assert not np.array_equal(imitate(fk, tg, XinrenSettings(g=0.0, window=4)),
                              imitate(fk, tg, XinrenSettings(g=1.0, window=4)))


def test_indicators_are_one_for_identical_and_fall_with_divergence():
    rng = np.random.default_rng(0)
    s0 = neutral_shape()
    t = np.linspace(0, np.pi, 40)
    human = s0[None] + np.sin(t)[:, None, None] * rng.normal(0, 3.0, (48, 2))[None]
    servos = 128 + 50 * np.sin(t)[:, None] * np.ones(7)
    same = similarity_metrics(human, human, servos)
    assert same == {"G_S": pytest.approx(100.0), "G_T": pytest.approx(100.0),
                    "G_D": pytest.approx(100.0)}
    last = same
    for k in (0.5, 1.0, 2.0, 4.0):
        robot = s0[None] + (human - s0) * (1 + 0.3 * k) + rng.normal(0, 0.3 * k, human.shape)
        jumpy = servos + (np.arange(40) % 3 == 0)[:, None] * 8.0 * k
        m = similarity_metrics(human, robot, jumpy)
        assert m["G_S"] < last["G_S"] and m["G_T"] < last["G_T"] and m["G_D"] <= last["G_D"]
        last = m
    assert last["G_D"] < 50
    with pytest.raises(InputError):
        similarity_metrics(human, human[:-1], servos)
    bad = human.copy()
    bad[3, 4, 0] = np.nan
    with pytest.raises(InputError):
        similarity_metrics(bad, human, servos)


def test_retarget_maps_neutral_to_s0_and_scales_displacements():
    rng = np.random.default_rng(0)
    neutral = np.c_[rng.uniform(30, 100, 68), rng.uniform(30, 110, 68)]
    neutral[36:42] += [-12, 0]  # keep the eyes apart
    neutral[42:48] += [12, 0]
    seq = np.stack([neutral, neutral + [3.0, 0.0], 2 * (neutral - neutral[30]) + neutral[30]])
    out = retarget_68_to_48(seq, neutral)
    assert out.shape == (3, 48, 2)
    np.testing.assert_allclose(out[0], neutral_shape(), atol=1e-9)
    np.testing.assert_allclose(out[1], neutral_shape(), atol=1e-9)  # translation is head motion
    np.testing.assert_allclose(out[2], neutral_shape(), atol=1e-9)  # so is a uniform scale
    moved = seq[0].copy()
    moved[48:68, 1] += 4.0  # the mouth moves down
    t = retarget_68_to_48(moved[None], neutral)[0]
    assert np.all(t[[3, 4, 38, 39, 40, 41, 42, 43], 1] > neutral_shape()[[3, 4, 38, 39, 40, 41, 42, 43], 1])
    with pytest.raises(InputError):
        retarget_68_to_48(np.zeros((3, 48, 2)), neutral)
    with pytest.raises(InputError):
        retarget_68_to_48(np.full((2, 68, 2), np.nan), neutral)


def test_bad_ik_settings_and_targets_are_rejected(models):
    fk = models["energy"]
    with pytest.raises(ConfigError):
        imitate(fk, np.zeros((5, 48, 2)), {"g": 0.5})  # a dict is not settings
    with pytest.raises(InputError):
        imitate(fk, np.zeros((5, 47, 2)))
    with pytest.raises(InputError):
        imitate(fk, np.full((5, 48, 2), np.nan))
    with pytest.raises(InputError):
        fit_fk_model("energy", np.full((200, 7), 300.0), np.zeros((200, 48, 2)), fk.s0, fk.c0)
    with pytest.raises(ConfigError):
        FKModel("quartic", fk.s0, fk.c0, {})


# ------------------------------------------------------------------------------------------ CLI

_SMALL = """
[xinren]
partitions = 2
n_train = 600
n_test = 100
bp_hidden = 8
bp_components = 8
bp_max_iter = 40
test_moments = 30
paper_solver_moments = 5
performer_series = 2
animator_per_category = 1
g_sweep = [0.0, 1.0]
habib_generations = 3
habib_popsize = 2
"""


def _run(args, cfg_path):
    return CliRunner().invoke(cli, ["--quiet", "--config", str(cfg_path), *args])


def _same_arrays(a, b):
    ra, rb = read_artefact(a, None, None), read_artefact(b, None, None)
    assert set(ra.arrays) == set(rb.arrays)
    for name in sorted(set(ra.arrays) - VOLATILE_ARRAYS):
        x, y = np.asarray(ra[name]), np.asarray(rb[name])
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name
    assert ra.config == rb.config and ra.seed == rb.seed


def test_cli_collect_fit_imitate_and_errors(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(_SMALL)
    out = tmp_path / "out"
    r = _run(["--out", str(out), "xinren", "collect", "--samples", "900"], cfg)
    assert r.exit_code == 0, r.output
    smp = read_artefact(out / "xinren_samples.h5", ARTEFACTS["xinren_samples"])
    assert smp["servo"].shape == (900, 7) and smp["shape"].shape == (900, 48, 2)
    r = _run(["--out", str(out), "xinren", "fit-fk"], cfg)
    assert r.exit_code == 0, r.output
    fk = load_fk(out / "xinren_fk.h5")
    assert fk.kind == "energy" and fk.params["A"].shape == (96, 7)
    assert (out / "xinren" / "table2.md").read_text().count("Verdict") == 1
    assert "(2 random 600/100 partitions)" in (out / "xinren" / "table2.md").read_text()
    assert (out / "xinren" / "fig4_point_deviation.png").stat().st_size > 1000
    fk_art = read_artefact(out / "xinren_fk.h5", ARTEFACTS["xinren_fk"])
    cond = fk_art.attrs["conditioning"]
    assert set(cond) == {*FK_KINDS, "jaeckel"} and cond["jaeckel"]["dropped"] == [5, 6]
    assert fk_art["evaluation/condition"].shape == (4, 2)
    table2 = (out / "xinren" / "table2.md").read_text()
    assert "| Condition number |" in table2 and "Jaeckel" not in table2
    r = _run(["--out", str(out), "xinren", "imitate"], cfg)
    assert r.exit_code == 0, r.output
    im = read_artefact(out / "xinren_imitation.h5", ARTEFACTS["xinren_imitation"])
    assert im["performer_servos_proposed"].min() >= 0 and im["performer_servos_proposed"].max() <= 255
    assert len(im.attrs["table5"]) == 4
    assert (out / "xinren" / "table5.csv").exists()
    assert [r["fit_condition"] for r in im.attrs["table5"]] == [
        cond[k]["condition"] for k in ("jaeckel", "cubic", "bp", "energy")]
    table5 = (out / "xinren" / "table5.md").read_text()
    assert "Fit condition number" in table5 and "2 constant input(s) dropped" in table5
    # a second run finds everything current
    r = CliRunner().invoke(cli, ["--config", str(cfg), "--out", str(out), "xinren", "imitate"])
    assert r.exit_code == 0 and "up to date" in r.output

    # the library gives the same artefacts as the CLI: same settings, same named streams
    # (--samples is an option of collect only: the other two store the configured samples)
    st = XinrenSettings.from_config(tomllib.loads(_SMALL)["xinren"])
    lib = tmp_path / "lib"
    samples = collect_samples(settings=st.replace(samples=900), rng=stream(0, "xinren.collect"))
    samples.write(lib / "xinren_samples.h5", seed=0)
    study = fit_fk(samples=samples, settings=st, rng=stream(0, "xinren.fit_fk"))
    study.write(lib / "xinren_fk.h5", seed=0)
    imitation = evaluate_imitation(models=study.models, settings=st,
                                   rng=stream(0, "xinren.imitate"))
    imitation.write(lib / "xinren_imitation.h5", seed=0)
    for name in ("xinren_samples.h5", "xinren_fk.h5", "xinren_imitation.h5"):
        _same_arrays(out / name, lib / name)
    assert study.summary().startswith(f"{lib / 'xinren_fk.h5'}: energy FK shape")
    assert imitation.summary().endswith(f"tables in {lib / 'xinren'}")
    # read back, the samples and models are the ones in memory
    back = XinrenSamples.read(out / "xinren_samples.h5")
    np.testing.assert_array_equal(back.shape, samples.shape)
    assert back.simulator == SimulatorSettings.from_config(st.simulator.record())
    fks = FKModelSet.read(out / "xinren_fk.h5")
    np.testing.assert_array_equal(fks.jaeckel, study.models.jaeckel)
    assert fitted_settings(out / "xinren_fk.h5", XinrenSettings()) == st

    # wrong schema: the samples file given as the FK file
    r = _run(["--out", str(out), "xinren", "imitate", "--fk-file",
              str(out / "xinren_samples.h5")], cfg)
    assert r.exit_code == 1 and "expected schema 'emoreact.xinren_fk'" in r.output
    assert len(r.output.strip().splitlines()) == 1
    # NaN in the samples
    arr = dict(smp.arrays)
    arr["shape"] = arr["shape"].copy()
    arr["shape"][3, 2, 0] = np.nan
    bad = tmp_path / "bad_samples.h5"
    write_artefact(bad, ARTEFACTS["xinren_samples"], arr)
    r = _run(["--out", str(out), "xinren", "fit-fk", "--samples-file", str(bad)], cfg)
    assert r.exit_code == 1 and "NaN" in r.output and len(r.output.strip().splitlines()) == 1
    with pytest.raises(InputError, match="shape contains NaN"):
        XinrenSamples.read(bad)
    # impossible options
    r = _run(["--out", str(out), "xinren", "imitate", "--g", "1.7"], cfg)
    assert r.exit_code == 1 and "g must lie in [0, 1]" in r.output
    r = _run(["--out", str(out), "xinren", "fit-fk", "--n-train", "5000"], cfg)
    assert r.exit_code == 1 and "do not fit" in r.output
    r = _run(["--out", str(out), "xinren", "collect", "--samples", "0", "--force"], cfg)
    assert r.exit_code == 1 and "--samples" in r.output
    # missing input: the message names the command that makes it
    r = _run(["--out", str(tmp_path / "empty"), "xinren", "fit-fk"], cfg)
    assert r.exit_code == 1 and "emoreact xinren collect" in r.output
    with pytest.raises(ArtefactError, match="emoreact xinren fit-fk"):
        FKModelSet.read(tmp_path / "empty" / "xinren_fk.h5")
