"""The IK's fast paths give the bits of the plain formulation (XIN-REN, seed Alg. 2).

:class:`FKEvaluator` splits ``value_and_jacobian`` and evaluates many trial points at once, and
``_gn`` batches the trials after a rejected one (:func:`_lm_tail`): all of it must reproduce
the one-trial-at-a-time bounded Levenberg-Marquardt loop exactly, servos and iteration counts.
"""

from __future__ import annotations

import numpy as np
import pytest

from emoreact.pipeline.xinren import (FK_KINDS, XinrenSettings, collect_samples, fit_fk_model,
                                      imitate, performer_sequences, retarget_68_to_48)
from emoreact.pipeline.xinren import _ik
from emoreact.pipeline.xinren._fk import FKEvaluator


@pytest.fixture(scope="module")
def models():
    s = collect_samples(settings=XinrenSettings(samples=400), rng=np.random.default_rng(3))
    st = XinrenSettings(bp_hidden=8, bp_components=6, bp_max_iter=20)
    return {k: fit_fk_model(k, s.servo, s.shape, s.s0, s.c0, rng=np.random.default_rng(1),
                            settings=st) for k in FK_KINDS}


def _gn_reference(fk, target, phi, g, x0, st):
    # the bounded Levenberg-Marquardt loop as first written: one trial at a time, the full
    # value and Jacobian at every trial
    ws = np.sqrt(g) / st.shape_scale
    wc2 = (1.0 - g) / st.servo_scale ** 2 if phi is not None else 0.0
    x = np.array(x0, dtype=float)
    eta = float(st.sqrt_eta)
    tol = float(st.gn_tol)

    def cost(psi, c):
        r = ws * (target - psi)
        return r @ r + (wc2 * np.sum((c - phi) ** 2) if wc2 else 0.0)

    psi, jac = fk.value_and_jacobian(x, eta)
    f = cost(psi, x)
    lam = 1e-3
    eye = np.eye(x.shape[0])
    it = 0
    for it in range(1, int(st.gn_max_iter) + 1):
        jr = ws * jac
        h = jr.T @ jr + wc2 * eye
        grad = -jr.T @ (ws * (target - psi)) + (wc2 * (x - phi) if wc2 else 0.0)
        free = ~(((x <= 0.0) & (grad > 0)) | ((x >= 255.0) & (grad < 0)))
        if not free.any():
            break
        all_free = free.all()
        hf = h if all_free else h[np.ix_(free, free)]
        dg = np.diag(hf) + 1e-9
        step = np.zeros_like(x)
        done = False
        while True:
            a = hf.copy()
            a.flat[:: len(a) + 1] += lam * dg
            try:
                sol = np.linalg.solve(a, -(grad if all_free else grad[free]))
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            if all_free:
                step = sol
            else:
                step[free] = sol
            xn = np.clip(x + step, 0.0, 255.0)
            psin, jacn = fk.value_and_jacobian(xn, eta)
            fn = cost(psin, xn)
            if fn <= f:
                moved = np.max(np.abs(xn - x))
                small = f - fn <= 1e-10 * max(f, 1e-12)
                x, psi, jac, f = xn, psin, jacn, fn
                lam = max(lam / 3.0, 1e-9)
                done = moved < tol or small
                break
            lam *= 4.0
            if lam > 1e8:
                done = True
                break
        if done:
            break
    return x, it


def _targets(fk):
    # performer series (mostly reachable) and an unreachable swing that pins servos at a bound
    perf = performer_sequences(np.random.default_rng(1), 2)
    series = [retarget_68_to_48(p["landmarks68"], p["neutral68"], robot_neutral=fk.s0)[:40]
              for p in perf]
    t = np.arange(16)[:, None, None]
    series.append(fk.s0[None] + np.where(np.arange(48)[None, :, None] % 2, 60.0, -60.0)
                  * np.sin(t / 3.0))
    return series


@pytest.mark.parametrize("kind", FK_KINDS)
def test_fk_evaluator_gives_the_bits_of_value_and_jacobian(models, kind):
    fk = models[kind]
    cs = np.random.default_rng(5).uniform(0.0, 255.0, (6, 7))
    cs[0] = fk.c0  # at rest, where the energy model's Jacobian column vanishes
    cs[1, 2] = 0.0
    for eta in (None, 1e-2):
        ev = fk.ik_evaluator(eta)
        assert isinstance(ev, FKEvaluator)
        psis, states = ev.values(cs)
        for i, c in enumerate(cs):
            val, jac = fk.value_and_jacobian(c, eta)
            psi, state = ev.value(c)
            np.testing.assert_array_equal(psi, val)
            np.testing.assert_array_equal(ev.jacobian(state), jac)
            np.testing.assert_array_equal(psis[i], val)
            np.testing.assert_array_equal(ev.jacobian(ev.state_of(states, i)), jac)


@pytest.mark.parametrize("kind, g", [("energy", 0.6), ("energy", 1.0), ("energy", 0.0),
                                     ("cubic", 0.6)])
def test_gn_gives_the_bits_of_the_one_trial_at_a_time_loop(models, monkeypatch, kind, g):
    fk = models[kind]
    st = XinrenSettings(g=g, window=4)
    tails = []
    real_tail = _ik._lm_tail
    monkeypatch.setattr(_ik, "_lm_tail", lambda *a: tails.append(1) or real_tail(*a))
    fast = [imitate(fk, t, st, return_iterations=True) for t in _targets(fk)]
    monkeypatch.setattr(_ik, "_gn", _gn_reference)
    ref = [imitate(fk, t, st, return_iterations=True) for t in _targets(fk)]
    for (s_fast, it_fast), (s_ref, it_ref) in zip(fast, ref):
        np.testing.assert_array_equal(s_fast, s_ref)
        np.testing.assert_array_equal(it_fast, it_ref)
    assert np.any((fast[-1][0] == 0.0) | (fast[-1][0] == 255.0))  # bounds were active
    assert bool(tails) == (kind == "energy")  # the batched tail ran (energy model only)
