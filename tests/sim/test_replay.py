"""`mfrsim replay`: one small run (module fixture), replayed complete and cut at several byte
offsets. References: the run's own summary.json, estimates made directly from the run's
in-memory epoch records, plain counting loops, and the closed form of the exact log det F
(DESIGN §5: sum_m [(M-1) log pi_m - sum_n log A_mn])."""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import socket

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import adversary
import sim.analysis.run
from control import FISHER_FORMS, estimate_empirical_mdp
from sim import load_log, load_scenario, scenario_to_toml
from sim.analysis.run import run_scenario
from sim.cli.main import main
from sim.engine.engine import Engine
from sim.replay.replay import ReplayError, ReplaySettings, replay_file, write_summary

OVERRIDES = [
    "run.exploration_epochs=80",
    "run.closed_loop_epochs=60",
    "run.log_flush_every_epochs=2",
]
MIN_PAIR_VISITS = 2
FAST = {"n_trials": 0}  # no Monte Carlo where the test does not need it


class _SpyEngine(Engine):
    """The engine, keeping every EpochRecord in memory (the run's own trajectory)."""

    records: list = []

    def step(self, action, phase):
        r = super().step(action, phase)
        _SpyEngine.records.append(r)
        return r


@contextlib.contextmanager
def _one_blas_thread():
    """One OpenBLAS thread while the run's small matrices are factorised (DESIGN §3: on the
    2-core machines threading slows them down ~10x). OPENBLAS_NUM_THREADS acts only before
    numpy is imported, so set it through the loaded libraries; a no-op where not found."""
    names = (
        ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
        ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
        ("openblas_set_num_threads", "openblas_get_num_threads"),
    )
    restore = []
    try:
        with open("/proc/self/maps") as f:
            paths = {
                ln.split()[5]
                for ln in f
                if len(ln.split()) >= 6 and "openblas" in os.path.basename(ln.split()[5]).lower()
            }
    except OSError:
        paths = set()
    for p in sorted(paths):
        try:
            lib = ctypes.CDLL(p)
        except OSError:
            continue
        for set_name, get_name in names:
            if hasattr(lib, set_name) and hasattr(lib, get_name):
                restore.append((getattr(lib, set_name), getattr(lib, get_name)()))
                getattr(lib, set_name)(1)
                break
    try:
        yield
    finally:
        for setter, n in restore:
            setter(n)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    scn = load_scenario("scenarios/test-small.toml", overrides=OVERRIDES, seed=0)
    _SpyEngine.records = []
    with pytest.MonkeyPatch.context() as mp, _one_blas_thread():
        mp.setattr(sim.analysis.run, "Engine", _SpyEngine)
        run_scenario(
            scn,
            out,
            plots=False,
            min_pair_visits=MIN_PAIR_VISITS,
            n_draws=20,
            scenario_toml=scenario_to_toml(scn),
        )
    return out, list(_SpyEngine.records)


@pytest.fixture(scope="module")
def full(run_dir):
    out, _ = run_dir
    return replay_file(out / "run.mcap", sample_sizes=(20, 60, 200), n_trials=10)


def test_complete_replay_reproduces_the_runs_summary_numbers_exactly(run_dir, full):
    out, _ = run_dir
    run = json.loads((out / "summary.json").read_text())
    s = full.summary
    assert s["span"]["complete"] and not s["span"]["truncated"]
    assert s["missing"] == []
    for kind in ("unmasked", "masked"):
        for name in FISHER_FORMS:
            assert s["plans"][kind]["logdet"][name] == run["plans"][kind]["logdet"][name], (
                kind,
                name,
            )
    est = run["adversary_estimate"]
    assert s["adversary"]["n_samples"] == est["n_samples"] == run["n_epochs"]["closed_loop"]
    assert s["adversary"]["mle"]["policy"] == est["policy"]
    assert s["adversary"]["mle"]["P"] == est["P"]
    err = s["adversary"]["mle"]["error_uniform"]
    assert err["tv_policy"] == run["realised"]["adversary_tv_policy"]
    assert err["tv_P"] == run["realised"]["adversary_tv_P"]
    assert s["closed_loop"]["cost"] == run["realised"]["cost"]
    assert s["closed_loop"]["occupation"] == run["realised"]["occupation"]
    assert s["empirical_mdp"]["counts"] == run["empirical_mdp"]["counts"]
    assert s["empirical_mdp"]["counts_match_exploration_epochs"] is True
    assert s["markov_test"]["recomputed"] == run["markov_test"]
    assert s["run_summary_check"]["all_equal"] is True
    assert {ph: s["epochs"][ph]["n"] for ph in run["n_epochs"]} == run["n_epochs"]
    assert s["series"]["exploration"]["sinr_db"] == run["series"]["sinr_db"]["exploration"]


def test_exact_logdet_of_the_logged_plan_matches_the_closed_form(full):
    # DESIGN §5: log det F (exact, free entries of A) = sum_m [(M-1) log pi_m - sum_n log A_mn]
    P = full.mdp["P"]
    pi = full.plans["masked"]["occupation"]
    mu = full.plans["masked"]["policy"]
    U, X, _ = P.shape
    M = X * U
    A = np.einsum("uij,jv->iujv", P, mu).reshape(M, M)
    ref = float(np.sum((M - 1) * np.log(pi.ravel()) - np.log(A).sum(axis=1)))
    got = full.summary["plans"]["masked"]["logdet"]["exact"]
    np.testing.assert_allclose(got, ref, rtol=1e-10)  # algebra: rounding only


def test_replay_estimates_equal_those_from_the_in_memory_trajectory(run_dir, full):
    _, records = run_dir
    ex = [r for r in records if r.phase == "exploration"]
    cl = [r for r in records if r.phase == "closed_loop"]
    scn = load_scenario("scenarios/test-small.toml", overrides=OVERRIDES, seed=0)
    emp = estimate_empirical_mdp(
        np.array([r.state_bin for r in ex] + [ex[-1].next_bin]),
        np.array([r.action for r in ex] + [0]),
        np.array([r.sinr_db for r in ex]),
        np.array([r.resource_cost for r in ex]),
        n_bins=scn.control.n_states,
        action_labels=tuple(scn.control.actions),
        alpha=scn.control.dirichlet_prior,
        level=0.99,
        chi=scn.control.chi_db,
        min_pair_visits=MIN_PAIR_VISITS,
    )
    np.testing.assert_array_equal(full.mdp["P"], emp.P)
    s = emp.bin_map[np.array([r.state_bin for r in cl] + [cl[-1].next_bin])]
    a = np.array([r.action for r in cl] + [cl[-1].action])
    np.testing.assert_array_equal(full.trajectory.states, s)
    np.testing.assert_array_equal(full.trajectory.actions, a)
    X, U = emp.n_states, emp.n_actions
    mle = adversary.estimate_mle(adversary.Trajectory(s, a), X, U)
    bayes = adversary.estimate_bayes(
        adversary.Trajectory(s, a), X, U, prior=scn.adversary.dirichlet_prior, level=0.95
    )
    for name, ref in (("mle", mle), ("bayes", bayes)):
        got = full.estimates[name]
        np.testing.assert_array_equal(got.policy, ref.policy)
        np.testing.assert_array_equal(got.P, ref.P)
        np.testing.assert_array_equal(got.A, ref.A)
    np.testing.assert_array_equal(
        full.estimates["bayes"].intervals["policy"], bayes.intervals["policy"]
    )
    # a second algorithm: the plan's MLE by a plain counting loop over the targets y_1..y_n
    cnt = np.zeros((X, U))
    for j, u in zip(s[1:], a[1:], strict=True):
        cnt[j, u] += 1
    seen = cnt.sum(axis=1) > 0
    np.testing.assert_allclose(
        full.estimates["mle"].policy[seen],
        cnt[seen] / cnt[seen].sum(axis=1, keepdims=True),
        rtol=1e-15,
    )


def _cut(data: bytes, n: int, path):
    path.write_bytes(data[:n])
    return path


def _first_offset(data: bytes, tmp_path, pred) -> int:
    """Smallest byte offset whose truncated file satisfies pred(RunLog) (bisection)."""
    lo, hi = 0, len(data)
    f = tmp_path / "probe.mcap"
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if pred(load_log(_cut(data, mid, f))):
            hi = mid
        else:
            lo = mid
    return hi


def test_truncated_files_replay_and_report_the_recovered_span(run_dir, full, tmp_path):
    out, _ = run_dir
    data = (out / "run.mcap").read_bytes()
    whole = load_log(out / "run.mcap")
    first_msg = _first_offset(data, tmp_path, lambda lg: len(lg.messages) > 0)
    with_plan = _first_offset(
        data,
        tmp_path,
        lambda lg: any(
            m.topic == "/control/plan" and m.data["kind"] == "masked" for m in lg.messages
        ),
    )
    offsets = {
        "metadata only": first_msg - 1,
        "mid exploration": (first_msg + with_plan) // 2,
        "before the plan": with_plan - 1,
        "mid closed loop": (with_plan + len(data)) // 2,
        "footer cut": len(data) - 10,
    }
    masked_full = full.summary["plans"]["masked"]["logdet"]
    for label, n in offsets.items():
        res = replay_file(
            _cut(data, n, tmp_path / f"cut{n}.mcap"), min_pair_visits=MIN_PAIR_VISITS, **FAST
        )
        sp = res.summary["span"]
        assert not sp["complete"] and sp["truncated"], label
        assert sp["bytes_used"] <= n and sp["file_size"] == n, label
        assert "TRUNCATED" in sp["description"], label
        assert res.summary["complete"] is False
        assert res.summary["holds_up_to_s"] == sp["holds_up_to_s"], label
        # what was recovered is a prefix of the complete file's messages
        k = sp["messages"]
        assert [
            (m.topic, m.log_time_ns, m.data) for m in load_log(tmp_path / f"cut{n}.mcap").messages
        ] == [(m.topic, m.log_time_ns, m.data) for m in whole.messages[:k]]
        per_topic: dict[str, int] = {}
        for m in whole.messages[:k]:
            per_topic[m.topic] = per_topic.get(m.topic, 0) + 1
        assert sp["messages_per_topic"] == per_topic, label
        t_last = max((m.log_time_ns for m in whole.messages[:k]), default=None)
        assert sp["holds_up_to_s"] == (None if t_last is None else t_last * 1e-9), label
        n_cl = sum(
            1
            for m in whole.messages[:k]
            if m.topic == "/control/epoch" and m.data["phase"] == "closed_loop"
        )
        assert res.summary["epochs"]["closed_loop"]["n"] == n_cl, label
        if label == "metadata only":
            assert k == 0 and sp["holds_up_to_s"] is None
            assert res.summary["source"]["scenario"] == "test-small"
            assert any("no epoch" in m for m in res.summary["missing"])
        if label == "before the plan":
            assert "masked" not in res.plans
            assert res.summary["adversary"]["available"] is False
        if label in ("mid closed loop", "footer cut"):
            assert res.summary["plans"]["masked"]["logdet"] == masked_full, label
            assert res.summary["adversary"]["n_samples"] == n_cl, label
        if label == "footer cut":
            assert k == len(whole.messages)
            assert res.summary["run_summary_check"]["all_equal"] is True
        if label in ("mid exploration", "before the plan") and "/control/mdp" not in per_topic:
            mdp = res.summary["empirical_mdp"]
            n_ex = res.summary["epochs"]["exploration"]["n"]
            if label == "before the plan" and n_ex == full.summary["epochs"]["exploration"]["n"]:
                # every exploration epoch recovered: the re-estimate is the run's own MDP
                assert mdp["P"] == full.summary["empirical_mdp"]["P"]
                assert mdp["bin_map"] == full.summary["empirical_mdp"]["bin_map"]
            if mdp["source"] is not None:  # re-estimated from the recovered epochs
                ep = [
                    m.data
                    for m in whole.messages[:k]
                    if m.topic == "/control/epoch" and m.data["phase"] == "exploration"
                ]
                bmap = np.array(mdp["bin_map"])
                N = np.zeros(np.shape(mdp["counts"]))
                for e in ep:
                    N[e["action"], bmap[e["state"]], bmap[e["next_state"]]] += 1
                np.testing.assert_array_equal(N, mdp["counts"])
    assert 0 < offsets["metadata only"] < offsets["mid exploration"] < offsets["before the plan"]


def test_not_mcap_and_foreign_mcap_get_clear_errors(tmp_path, capsys):
    txt = tmp_path / "notes.mcap"
    txt.write_text("this is not a log\n")
    with pytest.raises(ReplayError, match="not an MCAP file"):
        replay_file(txt)
    foreign = tmp_path / "camera.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="someone else")
        sid = w.register_schema(name="img", encoding="jsonschema", data=b'{"type":"object"}')
        cid = w.register_channel(topic="/camera/image", message_encoding="json", schema_id=sid)
        w.add_message(channel_id=cid, log_time=1, publish_time=1, data=b'{"px":1}')
        w.finish()
    with pytest.raises(ReplayError, match="not an mfrsim run log.*camera/image"):
        replay_file(foreign)
    for bad in (txt, foreign, tmp_path / "missing.mcap"):
        assert main(["replay", str(bad), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert "mfrsim replay: error:" in err and "Traceback" not in err


def test_settings_are_validated():
    with pytest.raises(ValueError, match="sample_sizes"):
        ReplaySettings(sample_sizes=(100, 50))
    with pytest.raises(ValueError, match="n_trials"):
        ReplaySettings(n_trials=-1)
    with pytest.raises(ValueError, match="bayes_level"):
        ReplaySettings(bayes_level=1.0)


def test_monte_carlo_error_curve_is_seeded_and_follows_the_crb(run_dir, full):
    cv = full.curves["policy"]
    assert cv.n_runs == 10 and list(cv.n_steps) == [20, 60, 200]
    again = replay_file(run_dir[0] / "run.mcap", sample_sizes=(20, 60, 200), n_trials=10)
    assert again.summary["error_vs_n"] == full.summary["error_vs_n"]
    other = replay_file(run_dir[0] / "run.mcap", sample_sizes=(20, 60, 200), n_trials=10, seed=99)
    assert other.summary["error_vs_n"] != full.summary["error_vs_n"]


def test_cli_writes_json_and_plots_same_bytes_no_paths(run_dir, tmp_path, capsys, monkeypatch):
    out, _ = run_dir
    # no scenario file (run from an empty directory) and no network (sockets refused)
    monkeypatch.chdir(tmp_path)

    def no_network(*a, **k):
        raise AssertionError("replay opened a socket")

    monkeypatch.setattr(socket, "socket", no_network)
    a, b = tmp_path / "a", tmp_path / "b"
    args = ["--adversary-samples", "20", "60", "--adversary-trials", "5", "--strict"]
    assert main(["replay", str(out / "run.mcap"), "--out", str(a), *args]) == 0
    text = capsys.readouterr().out
    assert "complete run log" in text and "run summary reproduced exactly" in text
    assert main(["replay", str(out / "run.mcap"), "--out", str(b), "--no-plots", *args]) == 0
    capsys.readouterr()
    assert (a / "replay.json").read_bytes() == (b / "replay.json").read_bytes()
    body = (a / "replay.json").read_text()
    assert str(tmp_path) not in body and str(out) not in body
    assert {p.name for p in a.glob("*.png")} == {
        "sinr.png",
        "scene.png",
        "plan.png",
        "adversary_error.png",
        "transitions.png",
        "tracks_truth.png",
        "ospa.png",
    }
    # a cut file: the console says up to which simulation time the outputs hold
    data = (out / "run.mcap").read_bytes()
    cut = _cut(data, int(0.8 * len(data)), tmp_path / "cut.mcap")
    c = tmp_path / "c"
    assert main(["replay", str(cut), "--out", str(c), "--adversary-trials", "0", "--no-plots"]) == 0
    text = capsys.readouterr().out
    s = json.loads((c / "replay.json").read_text())
    assert s["span"]["truncated"] and f"t <= {s['span']['holds_up_to_s']:g} s" in text
    write_summary(replay_file(cut, n_trials=0), tmp_path / "d")
    assert (tmp_path / "d" / "replay.json").read_bytes() == (c / "replay.json").read_bytes()


def test_misreading_adversary_from_the_log(run_dir, full):
    assert full.summary["adversary"]["misreading"]["reason"].startswith("the adversary reads")
    kw = {"n_trials": 0, "action_confusion": 0.25, "sinr_noise_db": 1.5}
    a = replay_file(run_dir[0] / "run.mcap", **kw)
    mr = a.summary["adversary"]["misreading"]
    true = full.trajectory
    np.testing.assert_array_equal(a.trajectory.states, true.states)  # truth unchanged
    assert mr["misread_actions"] == int(np.sum(np.array(mr["observed_actions"]) != true.actions))
    assert mr["misread_states"] == int(np.sum(np.array(mr["observed_states"]) != true.states))
    assert mr["n_observations"] == true.states.size
    np.testing.assert_allclose(np.sum(mr["state_confusion"], axis=1), 1.0, rtol=1e-12)
    assert a.estimates["em"].method == "em" and "converged" in mr["em"]["info"]
    naive = adversary.estimate_mle(
        adversary.Trajectory(np.array(mr["observed_states"]), np.array(mr["observed_actions"])),
        *a.estimates["em"].policy.shape,
    )
    np.testing.assert_array_equal(a.estimates["mle_misread"].policy, naive.policy)
    # the run's own numbers are untouched by the observer model; seeded: same file, same bytes
    assert a.summary["run_summary_check"]["all_equal"] is True
    assert replay_file(run_dir[0] / "run.mcap", **kw).summary == a.summary


def test_a_damaged_chunk_loses_that_chunk_only(run_dir, tmp_path):
    out, _ = run_dir
    data = bytearray((out / "run.mcap").read_bytes())
    whole = load_log(out / "run.mcap")
    with open(out / "run.mcap", "rb") as fh:  # the middle chunk of the log, from its index
        chunks = sorted(
            make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    c = chunks[len(chunks) // 2]
    mid = c.chunk_start_offset + c.chunk_length // 2
    data[mid] ^= 0xFF  # one flipped byte inside that chunk's compressed records
    f = tmp_path / "flipped.mcap"
    f.write_bytes(bytes(data))
    res = replay_file(f, n_trials=0, min_pair_visits=MIN_PAIR_VISITS)
    sp = res.summary["span"]
    assert sp["truncated"] and "DAMAGED" in sp["description"]
    (dmg,) = sp["recovery"]["damaged_ranges"]
    assert dmg["start_byte"] <= mid < dmg["end_byte"] and dmg["chunks_lost"] == 1
    k = sp["messages"]
    assert k == len(whole.messages) - dmg["messages_lost"] and dmg["messages_lost"] > 0
    assert sp["holds_up_to_s"] == max(m.log_time_ns for m in whole.messages) * 1e-9
    assert res.summary["run_summary_check"]["available"]  # the summary past it survived


def test_a_run_closed_as_interrupted_is_whole_but_incomplete(tmp_path):
    from sim import Recorder
    from sim.log.run_topics import run_registry

    p = tmp_path / "interrupted.mcap"
    rec = Recorder(p, registry=run_registry(), seed=1)
    rec.open()
    rec.write(
        "/control/epoch",
        {
            "epoch": 0,
            "phase": "warmup",
            "t_s": 0.0,
            "state": -1,
            "action": 0,
            "action_label": "fine_scan",
            "sinr_db": 3.0,
            "next_state": 0,
            "resource_cost": 0.1,
            "time_used_s": 0.1,
            "energy_j": 1.0,
            "n_detections": 0,
        },
        time_s=0.0,
    )
    rec.close("interrupted", "KeyboardInterrupt: ")
    res = replay_file(p, n_trials=0)
    sp = res.summary["span"]
    assert not sp["complete"] and sp["writer_status"] == "interrupted"
    assert sp["stopped_at_byte"] is None  # read to the footer (+ 8-byte magic)
    assert sp["file_size"] - 8 <= sp["bytes_used"] <= sp["file_size"]
    assert sp["description"].startswith("INCOMPLETE run") and sp["holds_up_to_s"] == 0.0
    assert any("scenario metadata" in m for m in res.summary["missing"])
    assert res.summary["epochs"]["warmup"]["n"] == 1


@pytest.mark.parametrize("n_bytes", [0, 10])
def test_an_empty_or_early_cut_file_says_so(tmp_path, n_bytes):
    path = tmp_path / "cut.mcap"
    path.write_bytes(b"\x89MCAP0\r\n\x01\x00"[:n_bytes])
    with pytest.raises(ReplayError, match=f"has {n_bytes} bytes: empty or cut"):
        replay_file(path)
