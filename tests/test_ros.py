"""ROS 2 bags (issue 11): every bag emoreact writes is read back with rosbags and compared value for
value with ``reaction.h5`` / the trajectory library; the controllers' trajectory rules refuse each
kind of bad JointTrajectory."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from click.testing import CliRunner

import emoreact
from emoreact.cli.main import cli
from emoreact.pipeline.artefacts import read_artefact
from emoreact.pipeline.errors import ArtefactError, ConfigError, InputError
from emoreact.pipeline import ros

NS = 1_000_000_000


# ------------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """The shipped models (no run folder): a real reaction chain in a second."""
    return emoreact.load_models(out=tmp_path_factory.mktemp("none"))


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 10-s synthetic talk: happy from 0.3 s to 4.5 s, then neutral (shipped models: one
    completed happy gesture, frames 13..175, then rest to the end)."""
    from emoreact.pipeline.faces import PrepareSettings, render_video

    path = tmp_path_factory.mktemp("ros") / "talk.mp4"
    render_video(path=path, settings=PrepareSettings(
        video_width=160, video_height=120, video_schedule="0:3, 0.3:4.8, 4.5:4.8, 5:3, 10:3"),
        rng=np.random.default_rng(0)).write()
    return path


@pytest.fixture(scope="module")
def reacted(clip, models, tmp_path_factory):
    """``(Reaction, reaction.h5)`` of the whole clip, its tracked frames fitted coarse to fine
    (``track_levels = 0``): the shipped real-face AAM follows a synthetic face's smile only so
    (from the finest level alone it reads this clip's smile at level ~3; README, tracked
    frames), and these tests are about the bag, which needs a completed gesture."""
    r = emoreact.react_video(clip, models=models,
                             settings=emoreact.ReactSettings(annotate=False, track_levels=0))
    h5 = r.write(tmp_path_factory.mktemp("react") / "talk")
    return r, h5


@pytest.fixture(scope="module")
def reacted_cut(models, tmp_path_factory):
    """A 3.2-s talk that turns happy at 2.2 s: the video ends inside the happy gesture, while the
    robot moves (shipped models, tracked frames coarse to fine as in ``reacted``: the gesture
    starts at frame 55 of 81; with the finest level alone this synthetic face's level stays
    within 0.2 of the band, which the onset's evidence bound does not answer)."""
    from emoreact.pipeline.faces import PrepareSettings, render_video

    folder = tmp_path_factory.mktemp("react_cut")
    render_video(path=folder / "talk.mp4", settings=PrepareSettings(
        video_width=160, video_height=120, video_schedule="0:3, 0.6:1.2, 1.6:3, 2.2:4.8, 3.2:4.8"),
        rng=np.random.default_rng(0)).write()
    r = emoreact.react_video(folder / "talk.mp4", models=models,
                             settings=emoreact.ReactSettings(annotate=False, track_levels=0))
    return r, r.write(folder / "talk")


def _h5(path):
    return read_artefact(path, "emoreact.reaction")


def _ns(t):
    return np.rint(np.asarray(t, np.float64) * 1e9).astype(np.int64)


def _time_ns(d) -> int:
    return d.sec * NS + d.nanosec


# -------------------------------------------------------------------- reaction bag, read back
def _check_reaction_bag(bag, h5, *, stopped: bool, video: str = "talk.mp4"):
    art = _h5(h5)
    t = art["time"]
    n = t.shape[0]
    ns = _ns(t)
    msgs = ros.read_bag(bag)
    assert {k: len(v) for k, v in msgs.items()} == {
        "/hoap3/joint_trajectory": 1, "/xinren/joint_trajectory": 1, "/emotion/level": n,
        "/emotion/raw_level": n,
        "/emotion/expression": int(np.isfinite(art["smoothed_level"]).sum())}
    custom = ros.bag_custom_data(bag)
    assert custom["emoreact.hoap3_stopped_at_end"] == ("true" if stopped else "false")
    assert custom["emoreact.video"] == video
    assert float(custom["emoreact.fps"]) == art.attrs["fps"]

    # HOAP-3: one JointTrajectory, a point per frame, exactly reaction.h5's plan
    (log, traj), = msgs["/hoap3/joint_trajectory"]
    assert log == ns[0] and _time_ns(traj.header.stamp) == 0 and traj.header.frame_id == "torso"
    assert list(traj.joint_names) == list(art["hoap3/joint_names"])
    assert len(traj.points) == n
    q, qd, qdd = art["hoap3/q"], art["hoap3/qd"], art["hoap3/qdd"]
    for i, p in enumerate(traj.points):
        got = _time_ns(p.time_from_start)
        assert got == ns[i] - ns[0] and abs(got * 1e-9 - (t[i] - t[0])) <= 1e-9
        np.testing.assert_array_equal(p.positions, q[i])
        assert p.effort.size == 0
        if i < n - 1 or not stopped:
            np.testing.assert_array_equal(p.velocities, qd[i])
            np.testing.assert_array_equal(p.accelerations, qdd[i])
    last = traj.points[-1]
    if stopped:  # the video ended mid-gesture: the robot stops on the last frame's pose
        assert np.abs(qd[-1]).max() > 1e-3
        assert not np.any(last.velocities) and not np.any(last.accelerations)
    ros.check_joint_trajectory(traj, joints=list(art["hoap3/joint_names"]))

    # XIN-REN: the 7 servo commands per frame, positions only
    (log, xin), = msgs["/xinren/joint_trajectory"]
    assert log == ns[0] and list(xin.joint_names) == ros.servo_joint_names()
    servos = art["xinren/servos"]
    assert len(xin.points) == n
    for i, p in enumerate(xin.points):
        assert _time_ns(p.time_from_start) == ns[i] - ns[0]
        np.testing.assert_array_equal(p.positions, servos[i].astype(np.float64))
        assert p.velocities.size == p.accelerations.size == p.effort.size == 0
    ros.check_joint_trajectory(xin)

    # the level per frame, at the frame's time
    for topic, name in (("/emotion/level", "smoothed_level"), ("/emotion/raw_level", "raw_level")):
        assert [m[0] for m in msgs[topic]] == list(ns)
        np.testing.assert_array_equal(np.array([m[1].data for m in msgs[topic]], np.float32),
                                      art[name])
    lo, hi = art.attrs["neutral_band"]
    lv = art["smoothed_level"]
    frames = np.flatnonzero(np.isfinite(lv))
    assert [m[0] for m in msgs["/emotion/expression"]] == list(ns[frames])
    for i, (log, e) in zip(frames, msgs["/emotion/expression"]):
        assert _time_ns(e.header.stamp) == ns[i]
        assert e.expression == ("sad" if lv[i] < lo else "happy" if lv[i] > hi else "neutral")
        assert e.valence == np.float32((float(lv[i]) - 3.0) / 2.0) and math.isnan(e.arousal)
        assert e.confidence == (1.0 if art["trusted"][i] else 0.0)
    return msgs


def test_reaction_bag_holds_what_reaction_h5_holds(reacted, tmp_path):
    r, h5 = reacted
    assert r.schedule.gestures[0].completed and not r.hoap.qd[-1].any()
    bag = ros.reaction_bag(h5, tmp_path / "a" / "reaction_bag")
    msgs = _check_reaction_bag(bag, h5, stopped=False)
    assert {e.expression for _, e in msgs["/emotion/expression"]} >= {"happy", "neutral"}
    # a Reaction in memory gives the very same bag, and a rerun replaces it with the same bytes
    again = ros.reaction_bag(r, tmp_path / "b" / "reaction_bag")
    for name in ("metadata.yaml", "reaction_bag.mcap"):
        assert (bag / name).read_bytes() == (again / name).read_bytes()
    first = (bag / "reaction_bag.mcap").read_bytes()
    ros.reaction_bag(h5, bag)
    assert (bag / "reaction_bag.mcap").read_bytes() == first
    assert sorted(p.name for p in bag.parent.iterdir()) == ["reaction_bag"]  # no partial left


def test_reaction_bag_of_a_video_cut_mid_gesture(reacted_cut, tmp_path):
    r, h5 = reacted_cut
    assert not r.schedule.gestures[-1].completed
    bag = ros.reaction_bag(h5, tmp_path / "cut_bag")
    _check_reaction_bag(bag, h5, stopped=True)


def test_react_rosbag_writes_the_bag_of_reaction_h5(clip, reacted, tmp_path):
    """``react --rosbag``: the bag beside reaction.h5 holds exactly what it holds (and is the bag
    of the in-memory reaction); a rerun keeps a current bag, and a skipped video whose bag is
    missing gets the same bag from its reaction.h5."""
    out = tmp_path / "o"
    conf = tmp_path / "coarse_to_fine.toml"            # the settings of the `reacted` fixture
    conf.write_text("[react]\ntrack_levels = 0\n")
    run = lambda *a: CliRunner().invoke(cli, [  # noqa: E731
        "--config", str(conf), "--out", str(out), "react", str(clip), "--no-video", "--rosbag", *a])
    r = run()
    assert r.exit_code == 0, r.output
    folder = out / "react" / "talk"
    bag = folder / "reaction_bag"
    assert r.output.strip().endswith("; ROS 2 bag reaction_bag/"), r.output
    _check_reaction_bag(bag, folder / "reaction.h5", stopped=False)
    first = {n: (bag / n).read_bytes() for n in ("metadata.yaml", "reaction_bag.mcap")}
    # the same reaction as react_video's in memory (annotate aside): the same bag bytes
    mem = ros.reaction_bag(reacted[0], tmp_path / "mem" / "reaction_bag")
    assert (mem / "reaction_bag.mcap").read_bytes() == first["reaction_bag.mcap"]
    stamp = (bag / "metadata.yaml").stat().st_mtime_ns
    r = run()
    assert r.exit_code == 0 and "up to date" in r.output and "ROS 2 bag" not in r.output
    assert (bag / "metadata.yaml").stat().st_mtime_ns == stamp
    for name in first:
        (bag / name).unlink()
    r = run()
    assert r.exit_code == 0 and r.output.strip().endswith(f"wrote its ROS 2 bag {bag}/"), r.output
    assert {n: (bag / n).read_bytes() for n in first} == first


def test_expression_names_the_classifiers_class(reacted):
    """With a classifier's probabilities, /emotion/expression names its top class (ROS4HRI's
    constants: fearful is "scared") with its probability as the confidence; a frame without
    them (no face) keeps the level's reading; valence is the level's either way."""
    from emoreact.pipeline.dataset import EXPRESSIONS
    from emoreact.pipeline.ros._reaction import ROS4HRI_EXPRESSIONS

    rec = ros.ReactionRecord.from_h5(reacted[1])
    n = rec.n_frames
    probs = np.random.default_rng(0).dirichlet(np.ones(7), n).astype(np.float32)
    probs[20] = np.eye(7, dtype=np.float32)[EXPRESSIONS.index("fearful")] * 0.9 + 0.1 / 7
    probs[21] = np.nan
    with_classes = dataclasses.replace(rec, expression=probs, expression_classes=EXPRESSIONS)
    got = {m.time_ns: m.message for m in ros.reaction_messages(with_classes).messages
           if m.topic == "/emotion/expression"}
    plain = {m.time_ns: m.message for m in ros.reaction_messages(rec).messages
             if m.topic == "/emotion/expression"}
    assert got.keys() == plain.keys() and len(got) > 100
    for i in range(n):
        t = _ns(rec.time[i])
        if t not in got:
            continue
        e, p = got[t], plain[t]
        assert e.valence == p.valence
        if i == 21:
            assert (e.expression, e.confidence) == (p.expression, p.confidence)
            continue
        k = int(np.argmax(probs[i]))
        assert e.expression == ROS4HRI_EXPRESSIONS[EXPRESSIONS[k]]
        assert e.confidence == np.float32(probs[i, k])
    assert got[_ns(rec.time[20])].expression == "scared"
    with pytest.raises(InputError, match="expression probabilities"):
        dataclasses.replace(rec, expression=probs[:5], expression_classes=EXPRESSIONS)


def test_expression_rules_on_a_record(reacted):
    """No expression before the first level; confidence 0 on untrusted frames; the band's
    bounds are neutral, as for the gesture law."""
    rec = ros.ReactionRecord.from_h5(reacted[1])
    lv = rec.smoothed.copy()
    trusted = rec.trusted.copy()
    lo, hi = rec.band
    lv[:3] = np.nan
    lv[3], lv[4], lv[5], lv[6] = lo, hi, np.nextafter(np.float32(lo), np.float32(0)), 4.9
    trusted[5:8] = False
    bag = ros.reaction_messages(dataclasses.replace(rec, smoothed=lv, trusted=trusted))
    expr = [m for m in bag.messages if m.topic == "/emotion/expression"]
    assert len(expr) == rec.n_frames - 3 and expr[0].time_ns == _ns(rec.time[3])
    assert [m.message.expression for m in expr[:4]] == ["neutral", "neutral", "sad", "happy"]
    assert [m.message.confidence for m in expr[:5]] == [1.0, 1.0, 0.0, 0.0, 0.0]
    level = [m.message.data for m in bag.messages if m.topic == "/emotion/level"]
    assert all(math.isnan(x) for x in level[:3]) and level[6] == np.float32(4.9)
    # frame times that do not increase are refused, with no bag
    with pytest.raises(InputError, match="strictly increasing"):
        t = rec.time.copy()
        t[10] = t[9]
        ros.reaction_messages(dataclasses.replace(rec, time=t))


def test_reaction_bag_errors(tmp_path, reacted):
    with pytest.raises(ArtefactError, match="emoreact react"):
        ros.reaction_bag(tmp_path / "none" / "reaction.h5", tmp_path / "bag")
    (tmp_path / "keep").mkdir()
    (tmp_path / "keep" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not a ROS 2 bag"):
        ros.reaction_bag(reacted[1], tmp_path / "keep")
    assert (tmp_path / "keep" / "notes.txt").read_text() == "mine"
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        ros.reaction_bag(reacted[1], tmp_path / "f")
    with pytest.raises(InputError, match="not a readable ROS 2 bag"):
        ros.read_bag(tmp_path / "keep")


@pytest.mark.parametrize("key,value,said", [
    ("smoothed_level", np.inf, "smoothed_level has 1 values outside"),
    ("raw_level", 7.5, "raw_level has 1 values outside"),
    ("hoap3/q", np.nan, "hoap3/q has non-finite"),
])
def test_a_damaged_level_or_command_is_refused_not_published(tmp_path, reacted, key, value, said):
    """A reaction.h5 whose level is outside 1..5 (NaN stays: a frame without a face) or whose
    joint plan is not a number is refused by name before a bag could carry it to a robot."""
    import shutil

    import h5py

    damaged = tmp_path / "reaction.h5"
    shutil.copyfile(reacted[1], damaged)
    with h5py.File(damaged, "r+") as f:
        d = f[key]
        v = d[()]
        v.flat[1] = value
        d[...] = v
    with pytest.raises(ArtefactError, match=said):
        ros.ReactionRecord.from_h5(damaged)


def test_a_nan_level_is_read_as_a_frame_without_a_reading(tmp_path, reacted):
    import shutil

    import h5py

    ok = tmp_path / "reaction.h5"
    shutil.copyfile(reacted[1], ok)
    with h5py.File(ok, "r+") as f:
        v = f["smoothed_level"][()]
        v[1] = np.nan
        f["smoothed_level"][...] = v
    assert np.isnan(ros.ReactionRecord.from_h5(ok).smoothed[1])


def test_failed_write_keeps_the_old_bag(tmp_path):
    msg = ros.float32(1.0)
    good = ros.RosBag([ros.BagMessage("/x", ros.FLOAT32_TYPE, 0, msg)])
    path = good.write(tmp_path / "bag")
    before = (path / "bag.mcap").read_bytes()
    broken = ros.RosBag([ros.BagMessage("/x", ros.FLOAT32_TYPE, 0, msg),
                         ros.BagMessage("/y", ros.JOINT_TRAJECTORY_TYPE, 1, msg)])  # wrong type
    with pytest.raises(AttributeError):  # rosbags cannot serialise a Float32 as a JointTrajectory
        broken.write(path)
    assert (path / "bag.mcap").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


# ----------------------------------------------------------------------- the controllers' rules
def _good():
    t = _ns([0.0, 0.5, 1.0])
    q = np.array([[0.0, 0.1], [0.2, 0.3], [0.4, 0.5]])
    qd = np.array([[0.0, 0.0], [0.4, 0.4], [0.0, 0.0]])
    return ros.joint_trajectory(["a", "b"], t, q, velocities=qd, accelerations=np.zeros((3, 2)))


def _bad(edit):
    m = copy.deepcopy(_good())
    edit(m)
    return m


def _set(point, **fields):
    def edit(m):
        for k, v in fields.items():
            setattr(m.points[point], k, v)
    return edit


BAD = {
    "no joint names": lambda m: setattr(m, "joint_names", []),
    "named twice": lambda m: setattr(m, "joint_names", ["a", "a"]),
    "empty trajectory": lambda m: setattr(m, "points", []),
    "one position per joint": _set(1, positions=np.zeros(0)),
    "1 positions for 2 joints": _set(2, positions=np.zeros(1)),
    "velocities must be empty or one per joint": _set(1, velocities=np.zeros(3)),
    "accelerations must be empty or one per joint": _set(0, accelerations=np.zeros(1)),
    "effort fields": _set(0, effort=np.zeros(2)),
    "not strictly increasing at point 2": _set(2, time_from_start=ros.duration(500_000_000)),
    "not strictly increasing at point 1": _set(1, time_from_start=ros.duration(0)),
    "not a valid duration": lambda m: setattr(m.points[2].time_from_start, "nanosec", NS),
    "still moves": _set(2, velocities=np.array([0.0, 1e-3])),
    "positions of joint 'b' is nan": _set(1, positions=np.array([0.0, np.nan])),
}


@pytest.mark.parametrize("what", list(BAD))
def test_validator_refuses_each_bad_trajectory(what):
    with pytest.raises(InputError, match="JointTrajectory refused: .*" + what.replace("(", r"\(")):
        ros.check_joint_trajectory(_bad(BAD[what]))


def test_validator_accepts_what_controllers_accept():
    ros.check_joint_trajectory(_good(), joints=["b", "a", "c"])
    # velocities and accelerations may be left empty; a sub-FLT_EPSILON end velocity passes
    ros.check_joint_trajectory(_bad(_set(1, velocities=np.zeros(0), accelerations=np.zeros(0))))
    ros.check_joint_trajectory(_bad(_set(2, velocities=np.array([1e-8, -1e-8]))))
    # effort for an effort controller: one per joint
    ros.check_joint_trajectory(_bad(_set(0, effort=np.ones(2))), allow_effort=True)
    with pytest.raises(InputError, match="effort must be empty or one per joint"):
        ros.check_joint_trajectory(_bad(_set(0, effort=np.ones(3))), allow_effort=True)
    with pytest.raises(InputError, match="not one of the controller's joints"):
        ros.check_joint_trajectory(_good(), joints=["a"])
    # the ROS 1 dict of the YAML/JSON export, with secs/nsecs
    from emoreact.pipeline.hoap3 import Trajectory, ros_message

    tr = Trajectory("happy", 4.0, 1.0, np.array([0.0, 1.0]), np.zeros((2, 2)), np.zeros((2, 2)),
                    np.zeros((2, 2)))
    msg = ros_message(tr, ["a", "b"])
    ros.check_joint_trajectory(msg)
    msg["points"][1]["time_from_start"] = {"secs": 0, "nsecs": 0}
    with pytest.raises(InputError, match="strictly increasing"):
        ros.check_joint_trajectory(msg)


# ------------------------------------------------------------ trajectory export --format rosbag
@pytest.fixture(scope="module")
def library():
    from emoreact.pipeline.hoap3 import load_library
    from emoreact.pipeline.models import shipped_path

    return load_library(shipped_path("trajectories"))


def test_every_library_trajectory_passes_the_rules(library):
    from emoreact.pipeline.hoap3 import ros_message

    for level in library.levels:
        tr = library.stored(float(level))
        ros.trajectory_messages(tr, library.joint_names)  # checks the bag's message
        ros.check_joint_trajectory(ros_message(tr, library.joint_names), allow_effort=True)


def test_export_rosbag_reads_back_as_the_library(library, tmp_path):
    from emoreact.pipeline.hoap3 import export_trajectory, joint_names, load_robot

    robot = load_robot(library.settings.robot_urdf, float(library.settings.armature))
    assert library.joint_names == joint_names(robot)  # the URDF's joints, in the model's order
    for level in (1.0, 3.0, 4.5):
        ex = export_trajectory(library, level=level, fmt="rosbag")
        assert ex.file_name == f"trajectory_L{level:.2f}_bag"
        bag = ex.write(tmp_path / ex.file_name)
        tr = library.stored(level)
        (log, msg), = ros.read_bag(bag)["/hoap3/joint_trajectory"]
        assert log == 0 and list(msg.joint_names) == library.joint_names
        assert len(msg.points) == tr.t.size
        for i, p in enumerate(msg.points):
            assert _time_ns(p.time_from_start) == _ns(tr.t[i])
            np.testing.assert_array_equal(p.positions, tr.q[i])
            np.testing.assert_array_equal(p.velocities, tr.qd[i])
            np.testing.assert_array_equal(p.accelerations, tr.qdd[i])
            assert p.effort.size == 0
        ros.check_joint_trajectory(msg, joints=library.joint_names)
        custom = ros.bag_custom_data(bag)
        assert custom["emoreact.kind"] == tr.kind and float(custom["emoreact.level"]) == tr.level
    with pytest.raises(ConfigError, match="bag folder"):
        export_trajectory(library, level=4.5, fmt="rosbag").write(tmp_path / "x.mcap")


def test_cli_export_rosbag(library, tmp_path):
    from emoreact.pipeline.models import shipped_path

    out = tmp_path / "o"
    run = lambda *a: CliRunner().invoke(cli, [  # noqa: E731
        "--out", str(out), "trajectory", "export", "--input", str(shipped_path("trajectories")),
        "--format", "rosbag", *a])
    r = run("--level", "5")
    assert r.exit_code == 0, r.output
    bag = out / "trajectory_L5.00_bag"
    assert f"wrote {bag}" in r.output
    (_, msg), = ros.read_bag(bag)["/hoap3/joint_trajectory"]
    np.testing.assert_array_equal(msg.points[-1].positions, library.stored(5.0).q[-1])
    r = run("--level", "5", "--output", str(bag))  # a rerun replaces its own bag
    assert r.exit_code == 0, r.output
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "a.txt").write_text("keep")
    r = run("--level", "5", "--output", str(tmp_path / "mine"))
    assert r.exit_code == 1 and "not a ROS 2 bag" in r.output
    assert (tmp_path / "mine" / "a.txt").read_text() == "keep"
