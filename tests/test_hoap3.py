"""HOAP-3 trajectory stage: URDF facts, teacher → Kalman → IK → retarget → spline → verification."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import artefact_differences, read_artefact
from emoreact.pipeline.config import load_config, resource_path
from emoreact.pipeline.errors import ArtefactError, ConfigError, InputError, LimitViolation
from emoreact.pipeline import hoap3 as h
from emoreact.pipeline.hoap3._urdfgen import hoap3_urdf_text
from emoreact.pipeline.registry import ARTEFACTS
from emoreact.pipeline.streams import stream


@pytest.fixture(scope="module")
def settings():
    return h.TrajectorySettings()


@pytest.fixture(scope="module")
def robot(settings):
    return h.robot_and_limits(settings)


@pytest.fixture(scope="module")
def demos(settings):
    return h.demonstrations(settings, stream(0, "trajectory.demonstrations"))


@pytest.fixture(scope="module")
def plans(robot, demos, settings):
    rb, limits = robot
    out = {}
    for kind, d in demos.items():
        out[kind] = h.plan_from_demonstration(d, rb, limits, settings)
    return out


def _q(model, **angles_deg):
    q = np.zeros(model.nq)
    for name, deg in angles_deg.items():
        q[model.joints[model.getJointId(name)].idx_q] = math.radians(deg)
    return q


def _hand(model, q, side="l"):
    d = model.createData()
    pin.framesForwardKinematics(model, d, q)
    return d.oMf[model.getFrameId(f"{side}_hand")].translation.copy()


# ------------------------------------------------------------------------------------ URDF facts


def test_urdf_is_the_generated_one():
    shipped = resource_path("robots", "hoap3_upper.urdf").read_text(encoding="utf-8")
    assert shipped == hoap3_urdf_text()
    assert "[M] Table 6.4-1" in shipped and "ESTIMATE" in shipped and "[S] line" in shipped


def test_masses(robot):
    model = robot[0].model
    assert model.nq == 10
    # upper body from [S]: torso 3.26 + 0.417, arms 2 x (0.210 + 0.234 + 0.1965 + 0.216), head
    total = sum(model.inertias[i].mass for i in range(model.njoints))  # [0] holds the fixed torso
    assert total == pytest.approx(3.26 + 0.417 + 2 * 0.8565 + 0.071 + 0.412, abs=1e-9)
    assert pin.computeTotalMass(model) == pytest.approx(2 * 0.8565 + 0.483, abs=1e-9)


def test_hand_positions_at_known_configurations(robot):
    model = robot[0].model
    sh, L = np.array([-0.035, 0.111, 0.125]), 0.111 + 0.171
    np.testing.assert_allclose(_hand(model, _q(model)), sh + [L, 0, 0], atol=1e-9)  # forward
    np.testing.assert_allclose(_hand(model, _q(model), "r"), sh * [1, -1, 1] + [L, 0, 0], atol=1e-9)
    np.testing.assert_allclose(_hand(model, _q(model, l_shoulder_pitch=90)), sh + [0, 0, -L],
                               atol=1e-9)  # +90° hangs the arm down
    np.testing.assert_allclose(_hand(model, _q(model, l_shoulder_pitch=-90)), sh + [0, 0, L],
                               atol=1e-9)
    np.testing.assert_allclose(_hand(model, _q(model, l_shoulder_roll=90)), sh + [0, L, 0],
                               atol=1e-9)  # left roll + is outward
    np.testing.assert_allclose(_hand(model, _q(model, r_shoulder_roll=-90), "r"),
                               sh * [1, -1, 1] + [0, -L, 0], atol=1e-9)  # right mirrors
    np.testing.assert_allclose(_hand(model, _q(model, l_elbow=-90)), sh + [0.111, 0, 0.171],
                               atol=1e-9)  # flexion is negative: the forearm lifts
    # hanging arm: yaw turns the bent forearm about the upper-arm axis
    q = _q(model, l_shoulder_pitch=90, l_elbow=-90)
    np.testing.assert_allclose(_hand(model, q), sh + [0.171, 0, -0.111], atol=1e-9)


def test_limits(robot):
    _, limits = robot
    deg = {n: (math.degrees(lo), math.degrees(hi))
           for n, lo, hi in zip(limits.names, limits.lower, limits.upper)}
    assert deg["l_shoulder_pitch"] == pytest.approx((-91, 151))
    assert deg["l_shoulder_roll"] == pytest.approx((-1, 96))
    assert deg["r_shoulder_roll"] == pytest.approx((-96, 1))
    assert deg["r_shoulder_yaw"] == pytest.approx((-91, 91))
    assert deg["l_elbow"] == pytest.approx((-115, 1))
    assert deg["head_yaw"] == pytest.approx((-60, 60))
    assert deg["head_pitch"] == pytest.approx((-45, 15))
    arm = [i for i, n in enumerate(limits.names) if not n.startswith("head")]
    head = [i for i, n in enumerate(limits.names) if n.startswith("head")]
    np.testing.assert_allclose(limits.torque_peak[arm], 3.0)
    np.testing.assert_allclose(limits.torque_avg[arm], 1.5)
    np.testing.assert_allclose(limits.torque_peak[head], 1.12)
    np.testing.assert_allclose(limits.torque_avg[head], 0.87)
    np.testing.assert_allclose(limits.velocity, math.radians(272.7), rtol=1e-6)


def test_load_robot_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        h.load_robot(tmp_path / "none.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><link", encoding="utf-8")
    with pytest.raises(InputError, match="bad.urdf"):
        h.load_robot(bad)


def test_robot_workspaces_are_independent():
    """Each Robot owns its model, data and RNEA pool: nothing is shared or cached between two."""
    a, b = h.load_robot(), h.load_robot(armature=0.01)
    assert a.model is not b.model and a.data is not b.data and a.pool is not b.pool
    rng = np.random.default_rng(2)
    q = rng.uniform(a.limits.lower, a.limits.upper, size=(20, a.nv))
    v, acc = rng.normal(size=(2, 20, a.nv))
    tau_b = h.inverse_dynamics(b, q, v, acc)
    tau_a = h.inverse_dynamics(a, q, v, acc, threads=2)  # grows a's pool only
    assert a.pool.size() == 2 and b.pool.size() == 1
    # b's armature (and nothing of a's) is in b's torques: rnea adds armature * qdd
    np.testing.assert_allclose(tau_b - tau_a, 0.01 * acc, atol=1e-12)
    np.testing.assert_array_equal(h.inverse_dynamics(b, q, v, acc), tau_b)
    # a third workspace with a's settings gives a's torques bit for bit, whatever ran before
    np.testing.assert_array_equal(h.inverse_dynamics(h.load_robot(), q, v, acc), tau_a)
    # the kinematics scratch space is per robot too
    hand = a.model.getFrameId("l_hand")
    pin.framesForwardKinematics(b.model, b.data, np.zeros(b.nq))
    before = b.data.oMf[hand].translation.copy()
    pin.framesForwardKinematics(a.model, a.data, q[0])
    np.testing.assert_array_equal(b.data.oMf[hand].translation, before)
    assert not np.allclose(a.data.oMf[hand].translation, before)
    with pytest.raises(ConfigError, match="armature"):
        h.load_robot(armature=-1.0)


# ------------------------------------------------------------------------------------ settings


def test_settings_defaults_are_default_toml():
    section = load_config()["trajectory"]
    got = h.TrajectorySettings().as_config()
    assert got == section
    assert {k: type(v) for k, v in got.items()} == {k: type(v) for k, v in section.items()}
    assert h.TrajectorySettings.from_config(section) == h.TrajectorySettings()


@pytest.mark.parametrize("bad,needle", [
    ({"level_step": -1.0}, "level_step"),
    ({"level_min": 4.0, "level_max": 2.0}, "level_min <= level_max"),
    ({"level_max": 6.0}, "level_max"),
    ({"neutral_band": [3.2, 2.8]}, "neutral_band"),
    ({"neutral_band": [3.0]}, "neutral_band"),
    ({"sad_duration": [8.0, 0.0]}, "sad_duration"),
    ({"rest_arm_deg": [85.0, 8.0, 0.0]}, "rest_arm_deg"),
    ({"torque_scale": 0.0}, "torque_scale"),
    ({"velocity_scale": -1.0}, "velocity_scale"),
    ({"armature": -0.1}, "armature"),
    ({"retime_max_s": 8.0}, "retime_max_s"),  # not beyond the 8 s gesture: retiming can't start
    ({"retime": "yes"}, "retime"),
    ({"threads": 0}, "threads"),
    ({"ik_substeps": 2.5}, "ik_substeps"),
    ({"via_points": 3}, "via_points"),
    ({"end_blend": 0.5}, "end_blend"),
    ({"kalman_model": "xx"}, "kalman_model"),
    ({"kalman_process_noise": 0.0}, "kalman_process_noise"),
    ({"drop_prob": 0.5}, "drop_prob"),
    ({"human_forearm_m": 1.2}, "human_forearm_m"),
    ({"null_space_gain": -1.0}, "null_space_gain"),
    ({"urdf": 3}, "urdf"),
    ({"plot_level_sad": 0.0}, "plot_level_sad"),
])
def test_bad_setting_refused_at_construction(bad, needle):
    with pytest.raises(ConfigError, match=needle):
        h.TrajectorySettings(**bad)
    with pytest.raises(ConfigError, match=needle):  # the same check from a config section
        h.TrajectorySettings.from_config(dict(load_config()["trajectory"], **bad))


def test_unknown_setting_is_an_error():
    with pytest.raises(ConfigError, match="nope"):
        h.TrajectorySettings.from_config({"nope": 1})
    with pytest.raises(ConfigError, match="level_stpe"):
        h.TrajectorySettings().replace(level_stpe=0.5)
    s = h.TrajectorySettings(level_step=1)  # kept as given: the stored config text says 1
    assert s.level_step == 1 and isinstance(s.level_step, int)
    assert s.replace(level_step=None) == s  # None = option not given


# --------------------------------------------------------------------------- teacher and Kalman


def test_teacher_deterministic_and_noisy(settings):
    a = h.demonstrations(settings, np.random.default_rng(3))
    b = h.demonstrations(settings, np.random.default_rng(3))
    np.testing.assert_array_equal(a["happy"].tags, b["happy"].tags)
    d = a["happy"]
    assert d.tags.shape == (len(d.t), 2, 3, 3)
    assert 1 / np.median(np.diff(d.t)) == pytest.approx(30.0)
    lost = np.isnan(d.tags).all(axis=(1, 2, 3))
    assert lost.sum() > 0 and np.isnan(d.tags).sum() == lost.sum() * 18
    err = np.nanstd(d.tags - d.truth)
    assert 0.007 < err < 0.013
    # tags are a human arm: shoulder-elbow 0.30 m, elbow-hand 0.28 m
    up, fo = h.link_lengths_from_tags(d.truth)
    assert up == pytest.approx(0.30, abs=1e-9) and fo == pytest.approx(0.28, abs=1e-9)


@pytest.mark.parametrize("model,smoother", [("cv", True), ("cv", False), ("ca", True)])
def test_kalman_reduces_noise(demos, model, smoother):
    d = demos["happy"]
    pos, vel = h.kalman_tags(d.t, d.tags, model=model, process_noise=2.0 if model == "cv" else 50.0,
                             measurement_noise=0.01, smoother=smoother)
    assert np.isfinite(pos).all()
    raw = np.sqrt(np.nanmean((d.tags - d.truth) ** 2))
    filt = np.sqrt(np.mean((pos - d.truth) ** 2))
    assert filt < (0.6 if smoother else 0.85) * raw
    true_vel = np.gradient(d.truth, d.t, axis=0)
    naive = np.sqrt(np.nanmean((np.gradient(d.tags, d.t, axis=0) - true_vel) ** 2))
    assert np.sqrt(np.mean((vel - true_vel) ** 2)) < (0.5 if smoother else 0.8) * naive


def test_smoother_beats_filter(demos):
    d = demos["sad"]
    f, _ = h.kalman_tags(d.t, d.tags, smoother=False)
    s, _ = h.kalman_tags(d.t, d.tags, smoother=True)
    assert np.mean((s - d.truth) ** 2) < np.mean((f - d.truth) ** 2)


def test_kalman_errors():
    with pytest.raises(InputError):
        h.kalman_tags(np.array([0.0, 0.0, 1.0]), np.zeros((3, 2)))
    with pytest.raises(ConfigError):
        h.kalman_tags(np.arange(3.0), np.zeros((3, 2)), model="xx")
    z = np.zeros((4, 2))
    z[:, 1] = np.nan
    with pytest.raises(InputError, match="no valid sample"):
        h.kalman_tags(np.arange(4.0), z)


# ------------------------------------------------------------------------------------------ IK


def test_human_ik_tracks_tags(demos):
    d = demos["happy"]
    arm = h.HumanArm(0.30, 0.28)
    vel = np.gradient(d.truth, d.t, axis=0)
    q = h.human_ik(arm, d.t, d.truth, vel, gain=10.0, substeps=4)
    rel = lambda tags: tags[:, :, 1:] - tags[:, :, :1]  # noqa: E731
    fk = np.stack([arm.tags(qk) for qk in q])
    err = np.linalg.norm(rel(fk) - rel(d.truth), axis=-1)
    assert err.max() < 0.01 and err.mean() < 0.004
    np.testing.assert_allclose(q, d.q_truth, atol=math.radians(3.0))


def test_null_space_keeps_away_from_limits_same_hand_path(robot, demos, settings):
    rb, limits = robot
    model = rb.model
    d = demos["sad"]
    pos, vel = h.kalman_tags(d.t, d.tags)
    ratio = 0.282 / 0.58
    x = ratio * (pos[:, 0, 2] - pos[:, 0, 0])
    xd = ratio * (vel[:, 0, 2] - vel[:, 0, 0])
    idx = h.arm_joint_indices(rb, "left")
    start = np.radians([85.0, 8.0, 80.0, -20.0])  # shoulder yaw near its +91° limit
    runs = {k: h.retarget_arm(rb, limits, "left", d.t, x, xd, start, null_gain=k)
            for k in (0.0, 20.0)}
    dist = {k: h.limit_distance(q, limits.lower[idx], limits.upper[idx]).min(axis=1)
            for k, q in runs.items()}
    assert dist[20.0].mean() > dist[0.0].mean() + 0.05
    assert dist[20.0][len(d.t) // 2:].min() > dist[0.0][len(d.t) // 2:].min()

    def hands(qa):
        out = []
        for qk in qa:
            q = np.zeros(model.nq)
            q[idx] = qk
            out.append(_hand(model, q) - np.array([-0.035, 0.111, 0.125]))
        return np.array(out)

    ha, hb = hands(runs[0.0]), hands(runs[20.0])
    assert np.abs(runs[0.0] - runs[20.0]).max() > math.radians(10)  # different joints ...
    assert np.linalg.norm(ha - hb, axis=1).max() < 0.004              # ... same hand path
    assert np.median(np.linalg.norm(hb - x, axis=1)) < 0.003          # ... the scaled teacher's
    with pytest.raises(ConfigError):
        h.retarget_arm(rb, limits, "left", d.t, x, xd, start, null_gain=-1.0)


# ------------------------------------------------------------------------------------- splines


def test_spline_c2_zero_end_velocity(plans):
    plan = plans["happy"][0]
    S = plan.spline()
    knots = plan.s[1:-1]
    eps = 1e-9
    for der in (0, 1, 2):
        np.testing.assert_allclose(S(knots - eps, der), S(knots + eps, der), atol=1e-4)
    np.testing.assert_allclose(S(plan.s), plan.q, atol=1e-12)  # through the via points
    tr = plan.sample(4.0, 200.0)
    assert len(tr.t) == 801 and tr.t[-1] == pytest.approx(4.0)
    np.testing.assert_allclose(tr.qd[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.q[0], tr.q[-1], atol=1e-12)  # starts and ends at rest
    fd = np.gradient(tr.q, tr.t, axis=0)
    np.testing.assert_allclose(fd[5:-5], tr.qd[5:-5], atol=2e-3)
    slow = plan.sample(8.0, 200.0)  # time scaling: same path, half the speed, a quarter accel.
    np.testing.assert_allclose(slow.q[::2], tr.q, atol=1e-12)
    np.testing.assert_allclose(slow.qd[::2], tr.qd / 2, atol=1e-12)
    np.testing.assert_allclose(slow.qdd[::2], tr.qdd / 4, atol=1e-10)


def test_durations_follow_level_law(settings):
    assert h.gesture_for_level(1.0, settings) == ("sad", 8.0)
    assert h.gesture_for_level(2.0, settings) == ("sad", pytest.approx(6.0))
    assert h.gesture_for_level(2.7, settings) == ("sad", pytest.approx(4.6))
    assert h.gesture_for_level(3.0, settings)[0] is None
    assert h.gesture_for_level(2.8, settings)[0] is None
    assert h.gesture_for_level(3.2, settings)[0] is None
    assert h.gesture_for_level(4.0, settings) == ("happy", pytest.approx(6.0))
    assert h.gesture_for_level(5.0, settings) == ("happy", 4.0)
    c = settings.replace(neutral_band=[2.0, 4.0])
    assert h.gesture_for_level(3.9, c)[0] is None and h.gesture_for_level(4.1, c)[0] == "happy"
    for bad in (0.5, 5.5, float("nan")):
        with pytest.raises(InputError):
            h.gesture_for_level(bad, settings)
    np.testing.assert_allclose(h.level_grid(settings), np.round(np.arange(1.0, 5.01, 0.1), 6))


# -------------------------------------------------------------------------------- verification


def test_torques_match_independent_checks(robot, plans):
    rb, limits = robot
    model = rb.model
    d = model.createData()
    rng = np.random.default_rng(1)
    q = rng.uniform(limits.lower, limits.upper, size=(50, model.nq))
    zero = np.zeros_like(q)
    tau = h.inverse_dynamics(rb, q, zero, zero)
    g = np.array([pin.computeGeneralizedGravity(model, d, qk).copy() for qk in q])
    np.testing.assert_allclose(tau, g, atol=1e-12)
    # by hand: forearm horizontal forward, gravity m g at its CoG 66.48 mm along it ([S] LARM4)
    col = limits.names.index("l_elbow")
    assert h.inverse_dynamics(rb, np.zeros((1, 10)), np.zeros((1, 10)), np.zeros((1, 10)))[0, col] \
        == pytest.approx(-0.216 * 9.81 * 0.0664766, rel=1e-6)
    # whole arm horizontal: shoulder pitch carries every link's m g times its CoG's reach ([S]
    # LARM1-4; the yaw link's DH frame is at the elbow, 0.111 m out); facts: about 0.69 N m
    reach = {0.210: -3.64197e-5, 0.234: 0.0463619, 0.1965: 0.111 - 0.00270991,
             0.216: 0.111 + 0.0664766}
    col = limits.names.index("l_shoulder_pitch")
    zero1 = np.zeros((1, 10))
    tau0 = h.inverse_dynamics(rb, zero1, zero1, zero1)[0]
    assert tau0[col] == pytest.approx(-9.81 * sum(m * x for m, x in reach.items()), rel=1e-6)
    assert abs(tau0[col]) == pytest.approx(0.69, abs=0.01)
    tr = plans["happy"][0].sample(4.0, 200.0)
    ref = np.array([pin.rnea(model, d, *x).copy() for x in zip(tr.q, tr.qd, tr.qdd)])
    np.testing.assert_allclose(h.inverse_dynamics(rb, tr.q, tr.qd, tr.qdd), ref, atol=1e-12)


def test_default_library_passes_with_margins(robot, plans, settings):
    rb, limits = robot
    p = {k: v[0] for k, v in plans.items()}
    for level in (1.0, 2.5, 3.0, 4.4, 5.0):
        tr = h.trajectory_for_level(rb, limits, p, level, settings)
        assert tr.report.ok and tr.duration == tr.nominal_duration
        assert (tr.report.margins["torque_peak"] > 0).all()
        assert (tr.report.margins["position"] >= 0).all()
        assert tr.tau.shape == tr.q.shape


def test_failure_path_and_retime(robot, plans, settings):
    rb, limits = robot
    plan = plans["happy"][0]
    one_second = plan.sample(1.0, 200.0, level=5.0)
    with pytest.raises(LimitViolation, match="velocity"):
        h.verify_trajectory(rb, limits, one_second, raise_on_violation=True)
    tight = limits.scaled(torque_scale=0.1)  # peak 0.3 N m: below the shoulder's gravity load
    rep = h.verify_trajectory(rb, tight, plan.sample(4.0, 200.0))
    assert not rep.ok and any("torque" in v for v in rep.violations)
    p = {k: v[0] for k, v in plans.items()}
    fast = settings.replace(happy_duration=[8.0, 1.0])
    with pytest.raises(LimitViolation, match="--retime"):
        h.trajectory_for_level(rb, limits, p, 5.0, fast)
    tr = h.trajectory_for_level(rb, limits, p, 5.0, fast, retime=True)
    assert tr.nominal_duration == 1.0 and 1.0 < tr.duration < 4.0 and tr.report.ok
    faster = plan.sample(tr.duration - 2 * settings.retime_tol_s, 200.0)
    assert not h.verify_trajectory(rb, limits, faster).ok  # it is the fastest (within tol)
    with pytest.raises(LimitViolation, match="cannot fix"):  # gravity alone breaks it
        h.fastest_duration(rb, limits.scaled(torque_scale=0.05), plan, 200.0, start=4.0,
                           max_duration=16.0)


# ------------------------------------------------------------------------------------ CSV input


def test_tag_csv_roundtrip_and_errors(tmp_path, demos):
    d = demos["sad"]
    p = h.write_tags_csv(tmp_path / "tags.csv", d.t, d.tags)
    back = h.read_tags_csv(p, "sad")
    np.testing.assert_allclose(back.tags, d.tags, atol=1e-6, equal_nan=True)
    lines = p.read_text().splitlines()
    cases = {
        "lacks column": [lines[0].replace("l_hand_z", "l_hand_w")] + lines[1:],
        "line 3, column 't'": lines[:2] + ["oops" + lines[2][lines[2].index(","):]] + lines[3:],
        "strictly increasing": lines[:3] + [lines[2]] + lines[4:],
        "frames": lines[:4],
        "cells": lines[:2] + [lines[2] + ",1"] + lines[3:],
    }
    for msg, content in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text("\n".join(content) + "\n")
        with pytest.raises(InputError, match=msg):
            h.read_tags_csv(bad, "sad")
    with pytest.raises(InputError, match="does not exist"):
        h.read_tags_csv(tmp_path / "missing.csv", "sad")


# --------------------------------------------------------------------------------- CLI, exports


def _parse_ros_yaml(text):
    """Just enough YAML for the exporter's output: checks shape and reads the flow lists."""
    pts, cur = [], None
    names = None
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("joint_names:"):
            names = json.loads(s.split(":", 1)[1])
        elif s.startswith("- positions:"):
            cur = {"positions": json.loads(s.split(":", 1)[1])}
            pts.append(cur)
        elif cur is not None and s.split(":")[0] in ("velocities", "accelerations", "effort"):
            cur[s.split(":")[0]] = json.loads(s.split(":", 1)[1])
        elif cur is not None and s.startswith(("secs:", "nsecs:")):
            cur[s.split(":")[0]] = int(s.split(":")[1])
    return names, pts


def test_library_build_is_what_the_cli_writes(tmp_path):
    """build_trajectory_library + write gives the CLI's artefact, array for array."""
    settings = h.TrajectorySettings(level_step=2.0)
    build = h.build_trajectory_library(settings=settings,
                                       rng=stream(0, "trajectory.demonstrations"))
    assert [t.level for t in build.trajectories] == [1.0, 3.0, 5.0]
    assert [t.kind for t in build.trajectories] == ["sad", "rest", "happy"]
    assert build.summary().startswith("3 levels, all within limits; tightest peak torque")
    lib_path = build.write(tmp_path / "lib" / "trajectories.h5", seed=0)
    out = tmp_path / "cli"
    r = CliRunner().invoke(cli, ["--out", str(out), "--seed", "0", "trajectory", "build",
                                 "--level-step", "2.0", "--no-plots"])
    assert r.exit_code == 0, r.output
    assert r.output.strip() == f"wrote {out / 'trajectories.h5'}: {build.summary()}"
    assert artefact_differences(lib_path, out / "trajectories.h5") == []
    art = read_artefact(lib_path, ARTEFACTS["trajectories"])
    np.testing.assert_array_equal(art["traj/5.000/tau"], build.trajectories[-1].tau)
    assert h.library_is_current(lib_path, settings=settings, seed=0, plots=False)
    assert not h.library_is_current(lib_path, settings=settings, seed=1, plots=False)
    assert not h.library_is_current(lib_path, settings=settings.replace(rate_hz=100.0), seed=0,
                                    plots=False)
    assert not h.library_is_current(lib_path, settings=settings, seed=0)  # no figures yet
    drawn = build.plot(lib_path.parent / "plots")
    assert {p.name for p in drawn} >= set(h.PLOT_FILES)
    assert h.library_is_current(lib_path, settings=settings, seed=0)
    # the stored settings come back as settings; a library's robot is its own workspace
    lib = h.load_library(lib_path)
    assert lib.settings == settings
    assert h.library_robot(lib).urdf == build.robot.urdf
    ex = h.export_trajectory(lib, level=4.9, fmt="csv")
    assert ex.file_name == "trajectory_L5.00.csv" and ex.trajectory.kind == "happy"
    np.testing.assert_array_equal(ex.trajectory.q, build.trajectories[-1].q)
    with pytest.raises(ConfigError, match=".csv file name"):
        ex.write(tmp_path / "L5.yaml")


def test_library_build_takes_given_demonstrations_and_checks_the_robot(demos):
    settings = h.TrajectorySettings(level_step=4.0)
    given = h.build_trajectory_library(settings=settings, rng=None, demos=demos)
    drawn = h.build_trajectory_library(settings=settings,
                                       rng=stream(0, "trajectory.demonstrations"))
    for kind in ("happy", "sad"):  # the module's demos fixture is the CLI's stream
        np.testing.assert_array_equal(given.plans[kind].q, drawn.plans[kind].q)
    with pytest.raises(ConfigError, match="demonstrations"):
        h.build_trajectory_library(settings=settings, rng=None, demos={"happy": demos["happy"]})
    with pytest.raises(ConfigError, match="not the one the settings name"):
        h.build_trajectory_library(settings=settings.replace(armature=0.01), rng=None,
                                   robot=h.load_robot(), demos=demos)


def test_export_checks_level_and_format_before_reading(tmp_path):
    missing = tmp_path / "none.h5"
    with pytest.raises(ConfigError, match="--level"):
        h.export_trajectory(missing, level=7.0)
    with pytest.raises(ConfigError, match="--format"):
        h.export_trajectory(missing, level=3.0, fmt="pdf")
    with pytest.raises(ArtefactError, match="emoreact trajectory build"):
        h.export_trajectory(missing, level=3.0)


def test_cli_build_export(tmp_path, demos):
    out = tmp_path / "o"
    csv_path = h.write_tags_csv(tmp_path / "happy.csv", demos["happy"].t, demos["happy"].tags)
    r = CliRunner().invoke(cli, ["--out", str(out), "--quiet", "trajectory", "build",
                                 "--level-step", "1.0", "--happy-csv", str(csv_path)])
    assert r.exit_code == 0, r.output
    lib = h.load_library(out / "trajectories.h5")
    np.testing.assert_allclose(lib.levels, [1, 2, 3, 4, 5])
    assert list(lib.kind) == ["sad", "sad", "rest", "happy", "happy"]
    np.testing.assert_allclose(lib.duration, [8, 6, 1, 6, 4])
    assert lib.ok.all() and not lib.retimed.any()
    for png in ("trajectory_left_arm", "trajectory_right_arm", "trajectory_torques_left",
                "trajectory_stick", "trajectory_demo_happy"):
        assert (out / "plots" / f"{png}.png").stat().st_size > 10_000
    tr = lib.stored(4.9)
    assert tr.level == 5.0 and tr.tau.shape == tr.q.shape
    exact = lib.at_level(5.0)
    np.testing.assert_allclose(exact.q, tr.q, atol=1e-12)
    # exports
    run = lambda *a: CliRunner().invoke(cli, ["--out", str(out), "trajectory", "export", *a])  # noqa: E731
    r = run("--level", "5", "--format", "csv")
    assert r.exit_code == 0, r.output
    with open(out / "trajectory_L5.00.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:2] == ["t", "q_head_yaw"] and len(rows) == len(tr.t) + 1
    np.testing.assert_allclose(np.array(rows[1:], float)[:, 1:11], tr.q, atol=1e-8)
    r = run("--level", "5", "--format", "ros", "--output", str(out / "m.json"))
    assert r.exit_code == 0, r.output
    msg = json.loads((out / "m.json").read_text())
    assert msg["joint_names"] == lib.joint_names and len(msg["points"]) == len(tr.t)
    last = msg["points"][-1]
    assert last["time_from_start"] == {"secs": 4, "nsecs": 0}
    np.testing.assert_allclose(last["positions"], tr.q[-1])
    r = run("--level", "1.3", "--format", "ros", "--exact")
    assert r.exit_code == 0, r.output
    names, pts = _parse_ros_yaml((out / "trajectory_L1.30.yaml").read_text())
    law = h.gesture_for_level(1.3, lib.settings)[1]
    assert names == lib.joint_names and len(pts) == int(round(law * 200)) + 1
    assert all(len(p["accelerations"]) == 10 for p in pts) and pts[1]["nsecs"] == 5_000_000
    # up to date: second build is skipped
    r = CliRunner().invoke(cli, ["--out", str(out), "trajectory", "build", "--level-step", "1.0",
                                 "--happy-csv", str(csv_path)])
    assert "up to date" in r.output


def test_cli_one_line_errors(tmp_path):
    out = tmp_path / "o"
    cases = [
        (["trajectory", "export", "--level", "3"], "make it with `emoreact trajectory build`"),
        (["trajectory", "export", "--level", "7"], "--level"),
        (["trajectory", "build", "--happy-csv", str(tmp_path / "x.csv")], "does not exist"),
        (["trajectory", "build", "--level-step", "2", "--torque-scale", "0.1", "--no-plots"],
         "torque"),
        (["trajectory", "build", "--level-step", "-1"], "level_step"),
    ]
    for args, needle in cases:
        r = CliRunner().invoke(cli, ["--out", str(out), *args])
        assert r.exit_code == 1, (args, r.output)
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("emoreact: error:") and needle in lines[0], \
            (args, r.output)
    assert not (out / "trajectories.h5").exists()


def test_cli_retime_reports_change(tmp_path):
    out = tmp_path / "o"
    args = ["--out", str(out), "trajectory", "build", "--level-step", "0.5", "--no-plots",
            "--velocity-scale", "0.6"]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 1 and "LimitViolation" not in r.output and "--retime" in r.output
    r = CliRunner().invoke(cli, [*args, "--retime"])
    assert r.exit_code == 0, r.output
    assert "retimed" in r.output and "-> " in r.output
    lib = h.load_library(out / "trajectories.h5")
    assert lib.ok.all() and lib.retimed.any()
    fast = lib.retimed
    assert (lib.duration[fast] > lib.nominal_duration[fast]).all()
    np.testing.assert_allclose(lib.duration[~fast], lib.nominal_duration[~fast])
    assert lib.kind[fast].tolist()[-1] == "happy" and lib.levels[fast][-1] == 5.0
