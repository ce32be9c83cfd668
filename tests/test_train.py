"""Tests of the emotion network and its trainers (issue 4): gradients, DE, determinism, errors, CLI.

Data: the documented random teacher of :mod:`emoreact.pipeline.emotion._synthetic` written as a
``features.h5`` through the artefact store, so no other stage is needed.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import artefact_differences, read_artefact, write_artefact
from emoreact.pipeline.config import dumps_toml, load_config
from emoreact.pipeline.emotion import (
    Architecture,
    TrainSettings,
    augment_T,
    binomial_crossover,
    evaluate,
    forward,
    load_emotion_model,
    load_features,
    loss_and_grad,
    model_is_current,
    population_forward,
    population_loss,
    run_backprop,
    run_de,
    run_sweep,
    select_donors,
    splits_from_arrays,
    sweep_is_current,
    teacher_features,
    train_emotion,
)
from emoreact.pipeline.emotion._sweep import build_cells, markdown_table, run_cells, summarise
from emoreact.pipeline.errors import ArtefactError, ConfigError, InputError
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.streams import stream


def _write_features(path, n=360, F=12, seed=1, **edit):
    d = teacher_features(n, F, np.random.default_rng(seed), n_subjects=15)
    names = d.pop("feature_names")
    d.update(edit)
    write_artefact(path, ARTEFACTS["features"], d, attrs={"feature_names": names})
    return path


def _splits(n=360, F=12, seed=1):
    d = teacher_features(n, F, np.random.default_rng(seed), n_subjects=15)
    return splits_from_arrays(d["features"], d["level"], d["subject"], d["split"],
                              d["detected"], d["converged"], d["feature_names"])


def _fast(**over) -> TrainSettings:
    """Small, quick [train] settings (early stopping off)."""
    keys = dict(de_generations=150, de_population=20, de_patience=0, bp_epochs=60,
                bp_patience=0, units=8)
    return TrainSettings(**{**keys, **over})


def _train(splits, settings, seed):
    return train_emotion(features=splits, settings=settings,
                         rng=np.random.default_rng(seed)).model


# ------------------------------------------------------------------------------------ network


@pytest.mark.parametrize("activation", ["tanh", "sigmoid"])
@pytest.mark.parametrize("loss", ["l1", "l2"])
def test_gradient_matches_finite_differences(activation, loss):
    rng = np.random.default_rng(3)
    arch = Architecture(5, (4, 3), activation)
    w = rng.normal(0, 0.7, arch.n_weights)
    X = rng.standard_normal((30, 5))
    y = rng.uniform(1, 5, 30)
    _, g = loss_and_grad(arch, w, X, y, loss)
    eps = 1e-6
    num = np.empty_like(w)
    for j in range(w.size):
        e = np.zeros_like(w)
        e[j] = eps
        num[j] = (loss_and_grad(arch, w + e, X, y, loss)[0]
                  - loss_and_grad(arch, w - e, X, y, loss)[0]) / (2 * eps)
    np.testing.assert_allclose(g, num, rtol=1e-4, atol=1e-7)


@pytest.mark.parametrize("hidden,activation", [((6,), "tanh"), ((5, 4), "sigmoid"),
                                               ((4, 3, 2), "threshold")])
def test_population_pass_equals_single_network_pass(hidden, activation):
    rng = np.random.default_rng(4)
    arch = Architecture(7, hidden, activation)
    pop = rng.normal(0, 0.5, (9, arch.n_weights)).astype(np.float32)
    X = rng.standard_normal((25, 7)).astype(np.float32)
    y = rng.uniform(1, 5, 25).astype(np.float32)
    batched = population_forward(arch, pop, augment_T(X))
    single = np.stack([forward(arch, p, X, clip=False) for p in pop])
    np.testing.assert_allclose(batched, single, rtol=1e-5, atol=1e-5)
    loss = population_loss(arch, pop, augment_T(X), y, "l1")
    np.testing.assert_allclose(loss, np.abs(single - y).mean(axis=1), rtol=1e-5)
    assert np.all((forward(arch, pop[0], X) >= 1) & (forward(arch, pop[0], X) <= 5))


def test_architecture_rejects_impossible_shapes():
    with pytest.raises(ConfigError, match="1..4"):
        Architecture(3, (2, 2, 2, 2, 2))
    with pytest.raises(ConfigError, match="activation"):
        Architecture(3, (2,), "relu6")
    with pytest.raises(ConfigError, match="gradient"):
        loss_and_grad(Architecture(3, (2,), "threshold"), np.zeros(11), np.zeros((2, 3)),
                      np.ones(2))


# ----------------------------------------------------------------------------------------- DE


def test_donors_are_distinct_and_np3_rule():
    rng = np.random.default_rng(0)
    for P in (4, 7, 50):
        r1, r2, r3 = select_donors(P, rng)
        i = np.arange(P)
        assert np.all((r1 != i) & (r2 != i) & (r3 != i) & (r1 != r2) & (r1 != r3) & (r2 != r3))
    r1, r2, r3 = select_donors(3, rng)
    assert np.all((r1 != np.arange(3)) & (r2 != np.arange(3)) & (r1 != r2))
    # a block of generations (run_de draws 32 at once): same rules on every row, and its first
    # row is what a single call from the same state draws
    for P in (3, 4, 50):
        one = select_donors(P, np.random.default_rng(5))
        r1, r2, r3 = select_donors(P, np.random.default_rng(5), 7)
        assert r1.shape == r2.shape == r3.shape == (7, P)
        i = np.arange(P)
        assert np.all((r1 != i) & (r2 != i) & (r1 != r2))
        if P >= 4:
            assert np.all((r3 != i) & (r1 != r3) & (r2 != r3))
            assert all(np.array_equal(a, b[0]) for a, b in zip(one, (r1, r2, r3)))
    with pytest.raises(ConfigError, match="de_population"):
        TrainSettings(de_population=2)


def test_donors_are_uniform_over_ordered_triples():
    # Every ordered triple of three distinct non-targets must be equally likely for every target
    # (P = 5: 4*3*2 = 24 triples per target); a wrong skip order would bias or miss triples.
    rng = np.random.default_rng(3)
    P, n = 5, 6000
    counts = np.zeros((P, P, P, P), dtype=int)
    for _ in range(n):
        r1, r2, r3 = select_donors(P, rng)
        counts[np.arange(P), r1, r2, r3] += 1
    for i in range(P):
        c = counts[i]
        assert np.count_nonzero(c) == 24 and c[i].sum() == c[:, i].sum() == c[:, :, i].sum() == 0
        expected = n / 24
        chi2 = float(((c[c > 0] - expected) ** 2 / expected).sum())
        assert chi2 < 60.0, chi2  # 23 degrees of freedom: P(chi2 > 60) < 1e-4


def test_binomial_crossover_rate_j_rand_and_exact_selection():
    rng = np.random.default_rng(4)
    P, D = 40, 300
    pop = rng.standard_normal((P, D)).astype(np.float32)
    mutant = rng.standard_normal((P, D)).astype(np.float32)
    for CR in (0.0, 0.3, 0.9, 1.0):
        trial = mutant.copy()
        mask = binomial_crossover(trial, pop, CR, rng)
        took = mask == -1
        assert set(np.unique(mask)) <= {-1, 0}
        # bit-exact choice between the two parents, never a blend
        assert np.array_equal(trial[took], mutant[took])
        assert np.array_equal(trial[~took], pop[~took])
        assert took.sum(axis=1).min() >= 1  # j_rand
        # rate CR (plus the forced j_rand), within 5 binomial standard deviations
        rate = CR + (1 - CR) / D
        sd = np.sqrt(rate * (1 - rate) / (P * D))
        assert abs(took.mean() - rate) <= 5 * sd + 1e-12
    a, b = mutant.copy(), mutant.copy()
    binomial_crossover(a, pop, 0.5, np.random.default_rng(9))
    binomial_crossover(b, pop, 0.5, np.random.default_rng(9))
    assert np.array_equal(a, b)


def test_de_finds_a_network_that_represents_the_target_exactly():
    # The target is a network of the same architecture: the global optimum has loss 0, reached
    # (up to the tanh sign/permutation symmetries) from any seed with a big enough population.
    rng = np.random.default_rng(5)
    arch = Architecture(3, (2,), "tanh")
    w_true = np.array([0.8, -0.5, 0.3, 0.1, -0.4, 0.6, 0.7, -0.2, 0.6, -0.5, 0.1])
    X = rng.standard_normal((150, 3)).astype(np.float32)
    y = forward(arch, w_true, X, clip=False).astype(np.float32)
    s = TrainSettings(de_population=60, de_generations=1500, de_F=0.5, de_CR=0.9,
                      de_init=(1.0,), de_bound=3.0, de_patience=0, de_loss="l2").de
    for seed in (0, 4):
        res = run_de(arch, augment_T(X), y, s, np.random.default_rng(seed))
        assert res.train_curve[-1] < 1e-8 * res.train_curve[0]
        assert np.all(np.diff(res.train_curve) <= 0)  # one-to-one selection keeps the best
        X_new = rng.standard_normal((50, 3))
        np.testing.assert_allclose(forward(arch, res.weights.astype(np.float64), X_new,
                                           clip=False),
                                   forward(arch, w_true, X_new, clip=False), atol=1e-3)


def test_de_dithering_and_bounds_and_time_budget():
    sp = _splits()
    arch = Architecture(12, (4,), "tanh")
    X1T = augment_T(sp.X["train"])
    s = TrainSettings(de_population=10, de_generations=30, de_dither=(0.4, 0.9), de_bound=0.5,
                      de_init=(0.3,), de_patience=0).de
    res = run_de(arch, X1T, sp.y["train"], s, np.random.default_rng(2))
    assert res.generations == 30 and res.evaluations == 310
    assert np.abs(res.population).max() <= 0.5
    s2 = dataclasses.replace(s, generations=10**6, time_budget=0.05)
    assert run_de(arch, X1T, sp.y["train"], s2, np.random.default_rng(2)).stopped == "time"


# -------------------------------------------------------------------------------- end to end


def test_training_is_deterministic_and_learns():
    sp = _splits()
    for method in ("de", "backprop", "hybrid"):
        s = _fast(method=method)
        a = _train(sp, s, 7)
        b = _train(sp, s, 7)
        np.testing.assert_array_equal(a.weights, b.weights)
        np.testing.assert_array_equal(a.curve["train"], b.curve["train"])
        c = _train(sp, s, 8)
        assert not np.array_equal(a.weights, c.weights)
        # Better than predicting the training mean for every held-out face.
        base = np.abs(sp.y["test"] - sp.y["train"].mean()).mean()
        assert a.metrics["test"]["mae"] < 0.8 * base, method
        assert a.curve["phase"].max() == (0 if method == "de" else 1)


def test_sgd_full_batch_and_minibatch_reduce_the_loss():
    sp = _splits()
    arch = Architecture(12, (6,), "tanh")
    for batch in (0, 16):
        s = TrainSettings(bp_optimizer="sgd", bp_lr=0.1, bp_momentum=0.3, bp_batch=batch,
                          bp_epochs=40, bp_patience=0, bp_loss="l1").bp
        res = run_backprop(arch, sp.X["train"], sp.y["train"], s, np.random.default_rng(0))
        assert res.train_curve[-1] < 0.7 * res.train_curve[0]


def test_metrics_definitions():
    y = np.array([1.0, 2.4, 2.5, 3.5, 3.6, 5.0])
    pred = np.array([1.4, 2.6, 2.4, 3.5, 4.6, 4.5])
    m = evaluate(pred, y, subject=np.array([0, 0, 0, 1, 1, 1]))
    # rounded half up: y -> 1 2 3 4 4 5, pred -> 1 3 2 4 5 5
    assert m["success"] == pytest.approx(100 * 3 / 6)
    # classes: y -> sad sad neutral neutral happy happy; pred -> sad neutral sad neutral happy happy
    assert m["confusion3"] == [[1, 1, 0], [1, 1, 0], [0, 0, 2]]
    assert m["accuracy3"] == pytest.approx(100 * 4 / 6)
    assert m["mae"] == pytest.approx(np.abs(pred - y).mean())
    assert m["subjects"] == 2
    assert evaluate(np.array([1.0, 3.5]), np.array([2.5, 3.0]))["within1"] == pytest.approx(50.0)


def test_model_round_trip_and_layout_check(tmp_path):
    sp = _splits()
    trained = train_emotion(features=sp, settings=_fast(), rng=np.random.default_rng(0))
    model = trained.model
    p = trained.write(tmp_path / "model.h5", seed=0)
    loaded = load_emotion_model(p)
    X = sp.X["test"]
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    # the stored held-out predictions read each test subject relative to its own median
    B = sp.baseline["test"] if loaded.baseline == "median" else None
    np.testing.assert_array_equal(loaded.predict(X, baseline=B), loaded.test["pred"])
    assert loaded.feature_names == sp.feature_names
    art = read_artefact(p, ARTEFACTS["model"])
    assert art["confusion3"].sum() == sp.n("test") and "curve/val" in art
    assert art.config == dumps_toml({"train": _fast().as_config()})
    assert art.inputs == []  # trained on arrays, not on a features.h5
    with pytest.raises(InputError, match="column 0 is 'x'"):
        loaded.predict(X, feature_names=["x"] + sp.feature_names[1:])
    with pytest.raises(InputError, match="expects"):
        loaded.predict(X[:, :5])
    Xn = X[:3].copy()
    Xn[1, 2] = np.nan
    out = loaded.predict(Xn)
    assert np.isnan(out[1]) and np.all(np.isfinite(out[[0, 2]]))
    with pytest.raises(ArtefactError, match=ARTEFACTS["model"].schema):
        load_emotion_model(_write_features(tmp_path / "features.h5"))


def test_feature_rows_selection_and_bad_inputs(tmp_path):
    d = teacher_features(100, 4, np.random.default_rng(0), n_subjects=10)
    d["detected"][:5] = False
    d["features"][:5] = np.nan  # undetected rows carry NaN: dropped, not an error
    d["converged"][5:8] = False
    sp = splits_from_arrays(d["features"], d["level"], d["subject"], d["split"], d["detected"],
                            d["converged"], d["feature_names"])
    assert sp.n_dropped == 8 and sum(sp.n(s) for s in ("train", "val", "test")) == 92
    bad = d["features"].copy()
    bad[50, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        splits_from_arrays(bad, d["level"], d["subject"], d["split"], d["detected"],
                           d["converged"], d["feature_names"])
    with pytest.raises(InputError, match="training split"):
        splits_from_arrays(d["features"], d["level"], d["subject"], np.full(100, 2),
                           d["detected"], d["converged"], d["feature_names"])
    with pytest.raises(InputError, match="feature_names"):
        splits_from_arrays(d["features"], d["level"], d["subject"], d["split"], d["detected"],
                           d["converged"], d["feature_names"][:3])
    with pytest.raises(ArtefactError, match="emoreact fit-aam"):
        load_features(tmp_path / "missing.h5")


def _run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def test_cli_trains_and_reports_errors_in_one_line(tmp_path):
    _write_features(tmp_path / "features.h5")
    r = _run(["--out", str(tmp_path), "train", "--generations", "40", "--population", "12",
              "--units", "6"])
    assert r.exit_code == 0, r.output
    assert "MAE" in r.output and (tmp_path / "model.h5").is_file()
    r = _run(["--out", str(tmp_path), "train", "--method", "backprop", "--epochs", "20"])
    assert r.exit_code == 0, r.output
    assert load_emotion_model(tmp_path / "model_backprop.h5").method == "backprop"
    bad_cases = [
        (["train", "--population", "2"], "de_population"),
        (["train", "--layers", "5"], "layers"),
        (["train", "--method", "backprop", "--activation", "threshold"], "threshold"),
        (["train", "--features", str(tmp_path / "nope.h5")], "emoreact fit-aam"),
        (["train", "--features", str(tmp_path / "model.h5")], ARTEFACTS["features"].schema),
    ]
    for args, msg in bad_cases:
        r = _run(["--out", str(tmp_path), *args])
        assert r.exit_code != 0, args
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("emoreact: error:") and msg in lines[0], \
            (args, r.output)
    d = teacher_features(60, 12, np.random.default_rng(0))
    d["split"][:] = 1
    names = d.pop("feature_names")
    write_artefact(tmp_path / "empty" / "features.h5", ARTEFACTS["features"], d,
                   attrs={"feature_names": names})
    r = _run(["--out", str(tmp_path / "empty"), "train"])
    assert r.exit_code == 1 and "training split has no usable rows" in r.output


def test_sweep_cells_and_tables():
    cfg = _fast(table1_epochs=5)
    t1 = build_cells("table1", cfg)
    assert len(t1) == 16 and {c["settings"].method for c in t1} == {"backprop"}
    assert {len(c["settings"].hidden) for c in t1} == {1, 2, 3, 4}
    t2 = build_cells("table2", cfg)
    assert [c["key"] for c in t2][:3] == [(3, 2), (3, 20), (3, 200)] and len(t2) == 15
    t2_long = build_cells("table2", _fast(de_generations=1000))
    assert len(t2_long) == 16 and t2_long[-1]["key"] == (20, 1000) and t2_long[-1]["paper"] is None
    sp = _splits(n=200)
    cells = [t2[0], t2[3], t1[0]]  # NP 3 and NP 10 with 2 generations, one backprop cell
    res = run_cells(sp, cells, 2, np.random.default_rng(0), workers=1)
    rows = summarise(cells, res)
    assert [r["n_seeds"] for r in rows] == [2, 2, 2]
    md = markdown_table("table2", rows[:2])
    assert "75.48" in md and "3†" in md and "±" in md
    again = run_cells(sp, cells, 2, np.random.default_rng(0), workers=1)
    assert [r["mae"] for r in again] == [r["mae"] for r in res]
    with pytest.raises(ConfigError, match="--sweep"):
        build_cells("table9", cfg)


def test_cli_sweeps_write_tables_and_skip_when_current(tmp_path):
    _write_features(tmp_path / "features.h5", n=240)
    base = ["--out", str(tmp_path), "train", "--generations", "250", "--epochs", "30",
            "--units", "6", "--seeds", "2"]
    r = _run([*base, "--sweep", "table2"])
    assert r.exit_code == 0, r.output
    sweep = tmp_path / "train_sweep"
    csv = (sweep / "table2.csv").read_text().splitlines()
    assert len(csv) == 1 + 16 and csv[0].startswith("population,generations,paper_success")
    assert (sweep / "fig19_de_convergence.png").stat().st_size > 1000
    runs = (sweep / "table2_runs.csv").read_text().splitlines()
    assert len(runs) == 1 + 16 * 2 and runs[0].startswith("population,generations,seed")
    assert "up to date" in _run([*base, "--sweep", "table2"]).output
    r = _run([*base, "--sweep", "compare"])
    assert r.exit_code == 0, r.output
    md = (sweep / "compare.md").read_text()
    assert "In backprop's time" in md and "At default settings" in md and "standard errors" in md
    r = _run(["--out", str(tmp_path), "train", "--full", "--seeds", "3"])
    assert r.exit_code != 0 and "--sweep" in r.output


def test_hybrid_continues_from_the_de_winner():
    sp = _splits()
    de = _train(sp, _fast(method="de"), 3)
    hy = _train(sp, _fast(method="hybrid"), 3)
    n_de = int((hy.curve["phase"] == 0).sum())
    np.testing.assert_array_equal(hy.curve["train"][:n_de], de.curve["train"])
    rel = sp.X["train"] - sp.baseline["train"] if de.baseline == "median" else sp.X["train"]
    std = (rel - de.x_mean) / de.x_std
    start, _ = loss_and_grad(de.arch, de.weights.astype(np.float64), std, sp.y["train"],
                             _fast().bp.loss)
    assert hy.curve["train"][n_de] == pytest.approx(start, rel=1e-5)
    assert hy.metrics["val"]["mae"] <= de.metrics["val"]["mae"] + 1e-9  # best-val kept


# ---------------------------------------------------------------------------- settings, API


def test_settings_defaults_are_the_toml_section_and_feed_both_trainers():
    toml = load_config()["train"]
    s = TrainSettings()
    assert s.as_config() == toml  # same keys, values and int/float types
    assert TrainSettings.from_config(toml) == s
    assert s.hidden == (toml["units"],) * toml["layers"]
    assert (s.de.population, s.de.generations, s.de.patience, s.de.dither, s.de.init) == \
        (toml["de_population"], toml["de_generations"], toml["de_patience"], None,
         tuple(toml["de_init"]))
    assert (s.bp.optimizer, s.bp.lr, s.bp.epochs, s.bp.loss) == \
        (toml["bp_optimizer"], toml["bp_lr"], toml["bp_epochs"], toml["bp_loss"])
    assert TrainSettings(layers=2, units=[5, 3]).hidden == (5, 3)
    assert TrainSettings(de_dither=[0.4, 0.9], time_budget=2.0).de.dither == (0.4, 0.9)
    assert TrainSettings(time_budget=2.0).bp.time_budget == 2.0
    # --loss sets the loss of the chosen method only (both for hybrid)
    assert (TrainSettings(method="de").with_loss("l2").de_loss,
            TrainSettings(method="de").with_loss("l2").bp_loss) == ("l2", toml["bp_loss"])
    assert TrainSettings(method="backprop").with_loss("l1").de_loss == toml["de_loss"]
    hy = TrainSettings(method="hybrid").with_loss("l2")
    assert (hy.de_loss, hy.bp_loss) == ("l2", "l2")


@pytest.mark.parametrize("bad,msg", [
    ({"de_population": 2}, "de_population"),
    ({"bp_lr": -0.01}, "bp_lr"),
    ({"bp_lr": 0}, "bp_lr"),
    ({"de_F": 0.0}, "de_F"),
    ({"de_CR": 1.5}, "de_CR"),
    ({"bp_momentum": 1.0}, "bp_momentum"),
    ({"de_generations": 10.5}, "integer"),
    ({"layers": 5}, "layers"),
    ({"layers": 2, "units": [4, 4, 4]}, "units lists 3 layers"),
    ({"units": 0}, "units"),
    ({"method": "annealing"}, "method"),
    ({"activation": "relu6"}, "activation"),
    ({"method": "backprop", "activation": "threshold"}, "threshold"),
    ({"method": "hybrid", "activation": "threshold"}, "differentiable"),
    ({"subject_baseline": "mean"}, "subject_baseline"),
    ({"de_dither": [0.9, 0.4]}, "de_dither"),
    ({"de_dither": [0.4]}, "de_dither"),
    ({"de_init": []}, "de_init"),
    ({"de_init": [6.0], "de_bound": 5.0}, "exceeds de_bound"),
    ({"de_loss": "huber"}, "de_loss"),
    ({"bp_optimizer": "rmsprop"}, "bp_optimizer"),
    ({"time_budget": -1.0}, "time_budget"),
    ({"sweep_workers": 0}, "sweep_workers"),
    ({"table1_loss": "l3"}, "table1_loss"),
])
def test_bad_settings_are_refused_by_the_settings_class(bad, msg):
    with pytest.raises(ConfigError, match=msg):
        TrainSettings(**bad)
    with pytest.raises(ConfigError, match=msg):  # the same check from a config section
        TrainSettings.from_config({**load_config()["train"], **bad})


def test_unknown_key_is_an_error():
    with pytest.raises(ConfigError, match="nope"):
        TrainSettings.from_config({"nope": 1})
    with pytest.raises(ConfigError, match="de_populaton"):
        TrainSettings().replace(de_populaton=10)


def _untimed(text: str) -> str:
    return re.sub(r"\d+(\.\d+)? s\b", "T s", text)


@pytest.mark.parametrize("method", ["de", "backprop"])
def test_library_call_and_cli_write_the_same_model(tmp_path, method):
    features = _write_features(tmp_path / "features.h5")
    args = ["--seed", "3", "--out", str(tmp_path), "train", "--method", method,
            "--generations", "40", "--population", "12", "--units", "6", "--epochs", "20"]
    r = _run(args)
    assert r.exit_code == 0, r.output
    cli_model = tmp_path / ("model.h5" if method == "de" else f"model_{method}.h5")
    settings = TrainSettings(method=method, de_generations=40, de_population=12, units=6,
                             bp_epochs=20)
    trained = train_emotion(features=load_features(features), settings=settings,
                            rng=stream(3, "train"))
    lib_model = trained.write(tmp_path / "lib" / "model.h5", seed=3)
    # every array bit for bit, the stored config text, seed and schema
    assert artefact_differences(cli_model, lib_model) == []
    assert _untimed(r.output.strip()) == _untimed(f"{cli_model}: {trained.summary()}")
    assert read_artefact(lib_model, ARTEFACTS["model"]).inputs[0]["path"] == str(features)
    assert model_is_current(lib_model, settings=settings, features=features, seed=3)
    assert not model_is_current(lib_model, settings=settings, features=features, seed=4)
    assert not model_is_current(lib_model, settings=settings.replace(units=7),
                                features=features, seed=3)
    assert "up to date" in _run(args).output


def test_library_sweep_equals_the_cli_sweep(tmp_path):
    features = _write_features(tmp_path / "features.h5", n=200)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[train]\ntable1_epochs = 8\nsweep_workers = 1\n")
    r = _run(["--config", str(cfg), "--out", str(tmp_path), "train", "--units", "4",
              "--seeds", "2", "--sweep", "table1"])
    assert r.exit_code == 0, r.output
    settings = TrainSettings(units=4, table1_epochs=8, sweep_workers=1)
    result = run_sweep(features=load_features(features), sweep="table1", settings=settings,
                       seeds=2, rng=stream(0, "train.sweep.table1"))
    lib = result.write(tmp_path / "lib", seed=0)
    cli = tmp_path / "train_sweep"
    for name in ("table1_runs.csv", "table1.csv"):
        rows = [[line.split(",") for line in (d / name).read_text().splitlines()]
                for d in (cli, lib)]
        timing = {i for i, c in enumerate(rows[0][0]) if c.startswith("seconds")}
        assert [[v for i, v in enumerate(row) if i not in timing] for row in rows[0]] == \
            [[v for i, v in enumerate(row) if i not in timing] for row in rows[1]], name
    assert _untimed(r.output.strip()) == _untimed(f"{cli}: {result.summary()}")
    assert result.summary().startswith("table1.csv, table1.md, table1_runs.csv (16 cells x 2")
    # the stamps agree: each folder is current for the other's inputs
    for d in (cli, lib):
        assert sweep_is_current(d, sweep="table1", settings=settings, features=features, seed=0,
                                seeds=2)
        assert not sweep_is_current(d, sweep="table1", settings=settings, features=features,
                                    seed=0, seeds=3)


def test_sweep_on_a_dask_cluster_is_the_local_pool_sweep(tmp_path):
    """``train --sweep --scheduler``: the same runs on a Dask LocalCluster (2 single-threaded
    workers) give the local pool's results bit for bit, and its tables (timing columns
    excepted)."""
    from dask.distributed import LocalCluster

    features = _write_features(tmp_path / "features.h5", n=200)
    settings = TrainSettings(units=4, table1_epochs=8, sweep_workers=2)
    pool = run_sweep(features=load_features(features), sweep="table1", settings=settings,
                     seeds=2, rng=stream(0, "train.sweep.table1"))
    cfg = tmp_path / "c.toml"
    cfg.write_text("[train]\ntable1_epochs = 8\nsweep_workers = 2\n")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        there = run_sweep(features=load_features(features), sweep="table1", settings=settings,
                          seeds=2, rng=stream(0, "train.sweep.table1"),
                          scheduler=cluster.scheduler_address)
        r = _run(["--config", str(cfg), "--out", str(tmp_path), "train", "--units", "4",
                  "--seeds", "2", "--sweep", "table1", "--scheduler", cluster.scheduler_address])
    assert r.exit_code == 0, r.output
    keys = ("cell", "rep", "seed", "mae", "success", "accuracy3", "within1", "val_mae", "steps")
    assert len(pool.results) == len(there.results) == 32
    for a, b in zip(pool.results, there.results):
        assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
        assert a["curve_train"].tobytes() == b["curve_train"].tobytes()
        assert a["curve_val"].tobytes() == b["curve_val"].tobytes()
    lib, dask = pool.write(tmp_path / "pool", seed=0), tmp_path / "train_sweep"
    for name in ("table1_runs.csv", "table1.csv"):
        rows = [[line.split(",") for line in (d / name).read_text().splitlines()]
                for d in (dask, lib)]
        timing = {i for i, c in enumerate(rows[0][0]) if c.startswith("seconds")}
        assert [[v for i, v in enumerate(row) if i not in timing] for row in rows[0]] == \
            [[v for i, v in enumerate(row) if i not in timing] for row in rows[1]], name
    assert sweep_is_current(dask, sweep="table1", settings=settings, features=features, seed=0,
                            seeds=2)
    r = _run(["--out", str(tmp_path), "train", "--scheduler", "tcp://127.0.0.1:9"])
    assert r.exit_code != 0 and "--sweep" in r.output
