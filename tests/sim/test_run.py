"""`mfrsim run` end to end on a small scenario: same seed -> identical summary and log
payloads; every message validates against the schema stored in the file; the results API;
the empirical MDP's counts agree with the logged epochs."""

import json

import jsonschema
import numpy as np
import pytest

from sim import load_log, load_scenario
from sim.analysis.run import load_run, run_scenario
from sim.cli.main import main
from sim.log.run_topics import run_registry

OVERRIDES = ["run.exploration_epochs=120", "run.closed_loop_epochs=60"]


def _run(out, seed=0):
    scn = load_scenario("scenarios/test-small.toml", overrides=OVERRIDES, seed=seed)
    return run_scenario(scn, out, validate=True, plots=False, min_pair_visits=3, n_draws=20)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    a, b = tmp_path_factory.mktemp("a"), tmp_path_factory.mktemp("b")
    _run(a)
    _run(b)
    return a, b


def _payloads(path):
    log = load_log(path / "run.mcap")
    return [(m.topic, m.log_time_ns, json.dumps(m.data, sort_keys=True)) for m in log.messages]


@pytest.mark.slow
def test_same_seed_gives_identical_summary_and_messages(two_runs):
    a, b = two_runs
    assert (a / "summary.json").read_bytes() == (b / "summary.json").read_bytes()
    assert _payloads(a) == _payloads(b)


@pytest.mark.slow
def test_every_message_validates_against_the_schema_in_the_file(two_runs):
    a, _ = two_runs
    log = load_log(a / "run.mcap")
    reg = run_registry()
    topics = {m.topic for m in log.messages}
    assert {
        "/physical/dwells",
        "/physical/detections",
        "/tracking/tracks",
        "/control/epoch",
        "/control/mdp",
        "/control/plan",
        "/adversary/estimate",
        "/run/summary",
    } <= topics
    for m in log.messages:
        jsonschema.Draft202012Validator(reg[m.topic].schema).validate(m.data)


@pytest.mark.slow
def test_logged_epochs_rebuild_the_empirical_counts(two_runs):
    a, _ = two_runs
    res = load_run(a)
    s = res.summary
    epochs = [
        m.data
        for m in res.log.messages
        if m.topic == "/control/epoch" and m.data["phase"] == "exploration"
    ]
    bmap = np.array(s["empirical_mdp"]["bin_map"])
    N = np.zeros_like(res.counts)
    for e in epochs:
        N[e["action"], bmap[e["state"]], bmap[e["next_state"]]] += 1
    np.testing.assert_array_equal(N, res.counts)
    assert res.P.shape == res.counts.shape
    np.testing.assert_allclose(res.policy("masked").sum(axis=1), 1.0, atol=1e-9)
    logged = [m.data["summary"] for m in res.log.messages if m.topic == "/run/summary"]
    assert logged == [s]


def test_cli_run_writes_outputs_and_rejects_bad_input(tmp_path, capsys):
    rc = main(
        [
            "run",
            "scenarios/test-small.toml",
            "--out",
            str(tmp_path),
            "--no-progress",
            "--min-pair-visits",
            "2",
            "--set",
            "run.exploration_epochs=40",
            "--set",
            "run.closed_loop_epochs=20",
            "--no-log",
            "--background-search",
            "none",
        ]
    )
    assert rc == 0
    assert json.loads((tmp_path / "summary.json").read_text())["background_search"] is None
    assert {p.name for p in tmp_path.glob("*.png")} == {
        "sinr.png",
        "transitions.png",
        "plans.png",
        "occupation.png",
        "tracks_truth.png",
        "ospa.png",
        "stap_sinr_loss.png",
        "stap_spectrum.png",
    }
    assert (tmp_path / "stap.json").is_file()
    assert main(["run", "scenarios/test-small.toml", "--set", "run.epoch_s=-1"]) == 2
    # the flag is checked, then validated with the scenario like --set
    assert main(["run", "--background-search", "fine_track"]) == 2
    assert (
        main(
            [
                "run",
                "scenarios/test-small.toml",
                "--set",
                "run.track_maintenance=background",
                "--background-search",
                "none",
            ]
        )
        == 2
    )
    assert "--set: run.background_search = 'none'" in capsys.readouterr().err


def test_load_run_rejects_a_directory_without_summary(tmp_path):
    with pytest.raises(FileNotFoundError, match="summary.json"):
        load_run(tmp_path)


@pytest.mark.slow
def test_full_cpi_fidelity_runs_end_to_end(tmp_path):
    scn = load_scenario(
        "scenarios/test-small.toml",
        overrides=[
            "run.fidelity=full_cpi",
            "control.n_states=2",
            "run.exploration_epochs=16",
            "run.closed_loop_epochs=4",
            "run.min_pair_visits=2",
        ],
    )
    s, _ = run_scenario(scn, None, log=False, plots=False, n_draws=5)
    assert s["fidelity"] == "full_cpi"
    assert s["n_epochs"]["exploration"] == 16 and s["n_epochs"]["closed_loop"] == 4


@pytest.mark.slow
def test_run_settings_metadata_and_platform_position_are_logged(two_runs):
    a, _ = two_runs
    res = load_run(a)
    assert res.log.metadata["run_settings"] == {
        "min_pair_visits": "3",
        "n_draws": "20",
        "level": "0.99",
        "background": "coarse_scan",
        "fidelity": "fast",
    }
    epochs = [m.data for m in res.log.messages if m.topic == "/control/epoch"]
    pos = np.array([e["platform_position_m"] for e in epochs])
    t = np.array([e["t_s"] for e in epochs])
    scn = load_scenario("scenarios/test-small.toml", overrides=OVERRIDES)
    # the platform flies along +x at its speed from the origin, at its altitude
    np.testing.assert_allclose(pos[:, 0], scn.platform.velocity_mps * t, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(pos[:, 1], 0.0, atol=1e-6)
    np.testing.assert_allclose(pos[:, 2], scn.platform.altitude_m, rtol=1e-12)


@pytest.mark.slow
def test_truth_is_logged_apart_from_measurements(two_runs):
    a, _ = two_runs
    log = load_run(a).log
    scn = load_scenario("scenarios/test-small.toml", overrides=OVERRIDES)
    truth = {m.data["epoch"]: m.data for m in log.messages if m.topic == "/truth/targets"}
    epochs = {m.data["epoch"]: m.data for m in log.messages if m.topic == "/control/epoch"}
    assert truth.keys() == epochs.keys()
    for k, tr in truth.items():
        # the snapshot is taken inside the epoch, on the platform's closed-form path
        assert epochs[k]["t_s"] <= tr["t_s"] < epochs[k]["t_s"] + scn.run.epoch_s
        x = scn.platform.velocity_mps * tr["t_s"]
        np.testing.assert_allclose(tr["platform"]["position_m"][0], x, rtol=1e-9, atol=1e-6)
        assert len(tr["targets"]) == len(scn.targets)
        assert all(t["rcs_m2"] > 0 for t in tr["targets"])
