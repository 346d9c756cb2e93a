"""The Foxglove companion topics: official schemas, every message valid, contents checked
against the mfrsim topics of the same run and against independent references (scipy's
rotations, numpy's eigendecomposition), the shipped layout, and ``run.log_topics``.
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from sim import load_scenario
from sim.analysis.run import run_scenario
from sim.intercept import LISTENER_TOPICS
from sim.log.foxglove import WELL_KNOWN, ellipse_2d, official_schema_bytes, quat_towards
from sim.log.foxglove_topics import COMPANION_TOPICS
from sim.log.layout import layout_bytes, layout_topics
from sim.log.run_topics import (
    RUN_TOPICS,
    TopicSelection,
    all_topics,
    log_topics_issues,
    resolve_log_topics,
)
from sim.scenario.fields import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SCHEMA_DIR = ROOT / "sim" / "log" / "foxglove_schemas"
MICRO = [
    "control.n_states=3",
    "run.exploration_epochs=36",
    "run.closed_loop_epochs=8",
    "run.min_pair_visits=2",
    "run.log_flush_every_epochs=4",
]
#: topic -> the well-known type it carries
WELL_KNOWN_TOPICS = {
    "/foxglove/tf": "FrameTransforms",
    "/foxglove/scene": "SceneUpdate",
    "/foxglove/angle_doppler": "RawImage",
    "/foxglove/log": "Log",
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fox")
    scn = load_scenario(ROOT / "scenarios/test-small.toml", overrides=MICRO)
    summary, _ = run_scenario(scn, out, plots=False)
    with open(out / "run.mcap", "rb") as f:
        r = make_reader(f)
        summ = r.get_summary()
        msgs = [
            (sch, ch, m, json.loads(m.data)) for sch, ch, m in r.iter_messages(log_time_order=False)
        ]
    return {"dir": out, "summary": summary, "mcap_summary": summ, "messages": msgs, "scn": scn}


def _by_topic(run, topic):
    return [(m.log_time, d) for _, ch, m, d in run["messages"] if ch.topic == topic]


def test_schema_files_are_byte_for_byte_the_documented_ones():
    text = (SCHEMA_DIR / "SOURCE.md").read_text()
    table = dict(re.findall(r"^\| (\w+)\.json \| ([0-9a-f]{64}) \|$", text, re.M))
    assert sorted(table) == sorted(WELL_KNOWN)
    for t in WELL_KNOWN:
        data = (SCHEMA_DIR / f"{t}.json").read_bytes()
        assert hashlib.sha256(data).hexdigest() == table[t]
        assert official_schema_bytes(t) == data
        assert json.loads(data)["title"] == f"foxglove.{t}"


def test_plain_mcap_reader_finds_each_well_known_schema_by_exact_name_and_encoding(run):
    summ = run["mcap_summary"]
    chans = {c.topic: c for c in summ.channels.values()}
    for topic, t in WELL_KNOWN_TOPICS.items():
        ch = chans[topic]
        sch = summ.schemas[ch.schema_id]
        assert sch.name == f"foxglove.{t}" and sch.encoding == "jsonschema"
        assert sch.data == official_schema_bytes(t)
        assert ch.message_encoding == "json"
        assert summ.statistics.channel_message_counts[ch.id] > 0
    for topic in ("/plot/epoch", "/plot/adversary"):
        assert summ.schemas[chans[topic].schema_id].name == f"mfrsim{topic.replace('/', '.')}.v1"


def test_every_companion_message_validates_against_the_official_schema(run):
    validators = {}
    n = dict.fromkeys(COMPANION_TOPICS, 0)
    for sch, ch, _, d in run["messages"]:
        if ch.topic not in n:
            continue
        v = validators.get(sch.id)
        if v is None:  # the schema as stored in the file (the official one, checked above)
            doc = json.loads(sch.data)
            v = validators[sch.id] = jsonschema.validators.validator_for(doc)(doc)
        errors = list(v.iter_errors(d))
        assert not errors, (ch.topic, errors[0].message)
        n[ch.topic] += 1
    # everything but the full-CPI image is written by a fast-fidelity run
    assert all(n[t] > 0 for t in COMPANION_TOPICS if t != "/foxglove/cpi"), n
    assert n["/foxglove/cpi"] == 0


def test_a_message_breaking_the_official_schema_is_refused():
    doc = json.loads(official_schema_bytes("Log"))
    v = jsonschema.validators.validator_for(doc)(doc)
    good = {
        "timestamp": {"sec": 1, "nsec": 0},
        "level": 2,
        "message": "m",
        "name": "n",
        "file": "f",
        "line": 0,
    }
    assert v.is_valid(good)
    assert not v.is_valid({**good, "level": "INFO"})
    assert not v.is_valid({k: x for k, x in good.items() if k != "name"})


def test_frames_and_truth_match_the_truth_topic(run):
    truth = dict(_by_topic(run, "/truth/targets"))
    tfs = _by_topic(run, "/foxglove/tf")
    scenes = dict(_by_topic(run, "/foxglove/scene"))
    assert len(tfs) == len(truth) == len(scenes)
    for t, tf in tfs:
        wp, pa = tf["transforms"]
        assert (wp["parent_frame_id"], wp["child_frame_id"]) == ("world", "platform")
        assert (pa["parent_frame_id"], pa["child_frame_id"]) == ("platform", "array")
        tr = wp["translation"]
        assert [tr["x"], tr["y"], tr["z"]] == truth[t]["platform"]["position_m"]
        ent = {e["id"]: e for e in scenes[t]["entities"]}["truth"]
        want = truth[t]["targets"]
        assert len(ent["spheres"]) == len(want)
        for s, a, w in zip(ent["spheres"], ent["arrows"], want, strict=True):
            p = s["pose"]["position"]
            assert [p["x"], p["y"], p["z"]] == w["position_m"]
            q = a["pose"]["orientation"]
            x_axis = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).apply([1.0, 0, 0])
            v = np.array(w["velocity_mps"])
            np.testing.assert_allclose(x_axis, v / np.linalg.norm(v), atol=1e-12)
            length = a["shaft_length"] + a["head_length"]
            assert math.isclose(length, 30.0 * np.linalg.norm(v), rel_tol=1e-12)


def test_track_ellipses_match_the_track_topic(run):
    tracks = dict(_by_topic(run, "/tracking/tracks"))
    n_checked = 0
    for t, scene in _by_topic(run, "/foxglove/scene"):
        ents = {e["id"]: e for e in scene["entities"]}
        for status in ("confirmed", "tentative"):
            want = [x for x in tracks[t]["tracks"] if x["status"] == status]
            got = ents[f"tracks/{status}"]
            assert [x["text"] for x in got["texts"]] == [f"T{x['id']}" for x in want]
            for s, w in zip(got["spheres"], want, strict=True):
                p, q = s["pose"]["position"], s["pose"]["orientation"]
                assert (p["x"], p["y"]) == (w["state"][0], w["state"][2])  # (x, vx, y, vy)
                R = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix()[:2, :2]
                a, b = s["size"]["x"] / 2, s["size"]["y"] / 2
                cov = R @ np.diag([a * a, b * b]) @ R.T
                np.testing.assert_allclose(
                    np.diag(cov), [w["covariance_diag"][0], w["covariance_diag"][2]], rtol=1e-9
                )
                n_checked += 1
    assert n_checked > 0


def test_ellipse_and_quaternion_closed_forms_against_numpy_and_scipy():
    rng = np.random.default_rng(3)
    for _ in range(200):
        A = rng.normal(size=(2, 2)) * rng.uniform(1, 1e3)
        cov = A @ A.T
        a, b, ang = ellipse_2d(cov)
        lam = np.linalg.eigvalsh(cov)
        np.testing.assert_allclose([b * b, a * a], lam, rtol=1e-9, atol=1e-9 * lam[1])
        major = np.array([math.cos(ang), math.sin(ang)])
        np.testing.assert_allclose(cov @ major, a * a * major, rtol=1e-7, atol=1e-7 * lam[1])
        v = rng.normal(size=3)
        q = quat_towards(v)
        rot = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]])
        np.testing.assert_allclose(rot.apply([1.0, 0, 0]), v / np.linalg.norm(v), atol=1e-12)
        # no roll: the body y axis stays horizontal
        assert abs(rot.apply([0, 1.0, 0])[2]) < 1e-12


def test_beams_one_wedge_per_dwell_and_numbers_match_the_epoch_topic(run):
    dwells = dict(_by_topic(run, "/physical/dwells"))
    epochs = dict(_by_topic(run, "/control/epoch"))
    plots = dict(_by_topic(run, "/plot/epoch"))
    assert len(plots) == len(epochs)
    for t, scene in _by_topic(run, "/foxglove/scene"):
        beams = {e["id"]: e for e in scene["entities"]}["beams"]
        assert sum(len(tr["points"]) for tr in beams["triangles"]) == 3 * len(dwells[t]["dwells"])
        assert beams["frame_id"] == "array"
    for t, p in plots.items():
        e = epochs[t]
        assert (p["sinr_db"], p["action"], p["state"], p["next_state"]) == (
            e["sinr_db"],
            e["action"],
            e["state"],
            e["next_state"],
        )
        assert p["mode"] == e["action_label"] and p["phase"] == e["phase"]


def test_running_adversary_error_ends_at_the_final_estimate(run):
    adv = _by_topic(run, "/plot/adversary")
    ((_, final),) = _by_topic(run, "/adversary/estimate")
    n_cl = run["summary"]["n_epochs"]["closed_loop"]
    assert [d["n_transitions"] for _, d in adv] == list(range(1, n_cl + 1))
    assert adv[-1][1]["tv_error_policy"] == pytest.approx(final["tv_error_policy"], rel=1e-12)
    assert adv[-1][1]["tv_error_P"] == pytest.approx(final["tv_error_P"], rel=1e-12)


def test_angle_doppler_images_and_log(run):
    imgs = [d for _, d in _by_topic(run, "/foxglove/angle_doppler")]
    labels = run["summary"]["action_labels"]
    assert [d["frame_id"] for d in imgs] == [f"angle_doppler/{m}" for m in labels]
    for d in imgs:
        v = np.frombuffer(base64.b64decode(d["data"]), "<f4").reshape(d["height"], d["width"])
        assert d["encoding"] == "32FC1" and d["step"] == 4 * d["width"]
        assert v.max() == 1.0 and v.min() >= 0.0
        # side-looking array: the clutter ridge omega = beta * vartheta passes through the
        # centre (broadside, zero Doppler), the main-beam clutter: near the peak
        assert v[d["height"] // 2, d["width"] // 2] > 0.8
    logs = [d for _, d in _by_topic(run, "/foxglove/log")]
    plans = [d for d in logs if d["name"] == "plans"]
    assert sorted(d["message"].split(" plan")[0] for d in plans) == sorted(run["summary"]["plans"])
    assert sum(d["name"] == "markov_test" for d in logs) == 2
    warn = [d for d in logs if d["name"] == "warnings"]
    assert len(warn) == len(run["summary"]["warnings"])


def test_layout_written_beside_the_run_names_logged_topics(run):
    f = run["dir"] / "layout.json"
    assert f.read_bytes() == layout_bytes()
    lay = json.loads(f.read_bytes())
    kinds = {k.split("!")[0] for k in lay["configById"]}
    assert {"3D", "Plot", "StateTransitions", "RosOut"} <= kinds
    logged = {ch.topic for ch in run["mcap_summary"].channels.values()}
    assert layout_topics() <= logged and "/foxglove/scene" in layout_topics()


def test_log_topics_groups_and_drops():
    ALL_TOPICS = all_topics()
    assert set(ALL_TOPICS) == set(RUN_TOPICS) | set(LISTENER_TOPICS) | set(COMPANION_TOPICS)
    assert resolve_log_topics(()) == frozenset(ALL_TOPICS)
    assert resolve_log_topics(["-foxglove"]) == frozenset(RUN_TOPICS + LISTENER_TOPICS)
    assert resolve_log_topics(["foxglove"]) == frozenset(COMPANION_TOPICS)
    assert resolve_log_topics(["mfrsim", "-/run/summary", "/plot/epoch"]) == frozenset(
        set(RUN_TOPICS + LISTENER_TOPICS) - {"/run/summary"} | {"/plot/epoch"}
    )
    assert resolve_log_topics(["-/foxglove/scene"]) == frozenset(ALL_TOPICS) - {"/foxglove/scene"}
    (issue,) = log_topics_issues(["/control/epoch", "-nothing"])
    assert issue[0] == "log_topics[1]" and issue[1] == "-nothing"
    with pytest.raises(ValueError, match="nothing"):
        TopicSelection(None, ("nothing",))
    with pytest.raises(ConfigError, match=r"log_topics\[0\]"):
        load_scenario(ROOT / "scenarios/test-small.toml", overrides=['run.log_topics=["-x"]'])


def test_dropping_the_companion_topics_builds_nothing(tmp_path):
    from sim.log.foxglove_topics import CompanionLogger
    from sim.log.recorder import Recorder

    scn = load_scenario(ROOT / "scenarios/test-small.toml", overrides=MICRO)
    rec = TopicSelection(Recorder(tmp_path / "x.mcap"), ("-foxglove",))
    fox = CompanionLogger(rec, scn, tuple(scn.control.actions))
    assert fox.on == frozenset()
    fox(None)  # returns before touching the record
    rec = TopicSelection(Recorder(tmp_path / "y.mcap"), ("/plot/epoch",))
    assert CompanionLogger(rec, scn, ()).on == {"/plot/epoch"}
