"""Replay scores tracks against truth (sim.analysis.truth): on a hand-built log the OSPA /
GOSPA series equal closed forms and tracking.ospa / gospa / gospa_decomposition recomputed
from the positions written; a micro run's series is finite and bounded and equals the
run's own in-memory scoring; a log without /truth/targets replays with the skip notice;
the plots (and the animation) exist, are non-trivial and pass the plot checker."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

import tracking
from sim import load_scenario, scenario_to_toml
from sim.analysis.run import run_scenario
from sim.cli.main import main
from sim.log.recorder import Recorder
from sim.log.run_topics import run_registry
from sim.replay.animate import animate_replay, animation_history, frame_rows
from sim.replay.plots import plot_replay
from sim.replay.replay import replay_file
from sim.replay.tables import open_run_log
from tests.sim.test_plots import problems, saved_figures

C, P = 2000.0, 2.0
#: per epoch: true targets (id, x, y, z) and tracks (id, status, x, y); CV state [x,vx,y,vy]
SCENE = [
    ([(1, 0.0, 0.0, 500.0), (2, 1000.0, 0.0, 800.0)], [(7, "confirmed", 300.0, 400.0)]),
    ([(1, 10.0, 0.0, 500.0), (2, 1010.0, 0.0, 800.0)], []),
    ([(1, 20.0, 0.0, 500.0)], [(7, "confirmed", 20.0, 3.0), (8, "confirmed", 9e3, 9e3)]),
    ([], [(7, "tentative", 5.0, 5.0)]),
    ([(3, 0.0, 0.0, 0.0)], [(7, "confirmed", 0.0, 2500.0), (9, "confirmed", 0.0, 10.0)]),
]


def _hand_log(path, *, truth: bool = True):
    with Recorder(path, registry=run_registry(), seed=1, validate=True) as rec:
        for k, (targets, tracks) in enumerate(SCENE):
            t = 5.0 * k
            rec.write("/control/epoch", {
                "epoch": k, "phase": "exploration", "t_s": t, "state": -1 if k == 0 else 1,
                "action": 0, "action_label": "fine_scan", "sinr_db": 12.0, "next_state": 1,
                "resource_cost": 0.5, "time_used_s": 1.0, "energy_j": 1.0, "n_detections": 0,
            }, time_s=t)  # fmt: skip
            rec.write("/tracking/tracks", {"epoch": k, "tracks": [
                {"id": i, "status": st, "state": [x, 1.0, y, 2.0],
                 "covariance_diag": [100.0, 1.0, 400.0, 1.0],
                 "position_covariance_m2": [[100.0, 50.0], [50.0, 400.0]],
                 "class": None, "nis": None}
                for i, st, x, y in tracks]}, time_s=t)  # fmt: skip
            if truth:
                rec.write("/truth/targets", {
                    "epoch": k, "t_s": t,
                    "platform": {"position_m": [100.0 * t, 0.0, 6000.0],
                                 "velocity_mps": [100.0, 0.0, 0.0]},
                    "targets": [{"id": i, "position_m": [x, y, z], "velocity_mps": [1.0, 0, 0],
                                 "rcs_m2": 5.0, "swerling": 1} for i, x, y, z in targets],
                }, time_s=t)  # fmt: skip
    return path


def test_hand_built_log_scores_equal_closed_forms_and_tracking_metrics(tmp_path):
    r = replay_file(_hand_log(tmp_path / "h.mcap"), n_trials=0, ospa_cutoff_m=C, ospa_order=P)
    ts = r.summary["truth_scoring"]
    assert ts["available"] and ts["cutoff_m"] == C and ts["order"] == P
    s = ts["series"]
    assert s["epoch"] == [0, 1, 2, 3, 4]
    # closed forms (Schuhmacher 2008 eq. 3; Rahmathullah 2017 eq. 1, alpha = 2), z ignored:
    # epoch 0: one track 500 m from target 1 (806 m from target 2), target 2 missed
    d = math.hypot(300.0, 400.0)
    assert s["ospa_m"][0] == pytest.approx(math.sqrt((d**2 + C**2) / 2), rel=1e-12)
    assert s["gospa_m"][0] == pytest.approx(math.sqrt(d**2 + C**2 / 2), rel=1e-12)
    assert s["ospa_m"][1] == C and s["gospa_m"][1] == pytest.approx(C, rel=1e-12)  # 2 missed
    assert s["ospa_m"][3] == 0.0 and s["n_tracks"][3] == 0  # a tentative track is no track
    # epoch 4: the track at 2.5 km is beyond c: one false, the other assigned at 10 m
    assert (s["n_missed"][4], s["n_false"][4]) == (0, 1)
    assert s["localisation"][4] == pytest.approx(100.0) and s["false"][4] == C**2 / 2
    for k, (targets, tracks) in enumerate(SCENE):
        X = np.array([(x, y) for _, x, y, _ in targets]).reshape(-1, 2)
        Y = np.array([(x, y) for _, st, x, y in tracks if st == "confirmed"]).reshape(-1, 2)
        assert s["ospa_m"][k] == tracking.ospa(X, Y, C, P)
        assert s["gospa_m"][k] == tracking.gospa(X, Y, C, P)
        g = tracking.gospa_decomposition(X, Y, C, P)
        assert (s["localisation"][k], s["missed"][k], s["false"][k]) == (
            g.localisation,
            g.missed,
            g.false,
        )
        assert (s["n_truth"][k], s["n_tracks"][k]) == (len(X), len(Y))
    st = ts["stats"]
    assert st["ospa_m"]["mean"] == pytest.approx(np.mean(s["ospa_m"]), rel=1e-12)
    assert st["ospa_m"]["max"] == max(s["ospa_m"])
    assert ts["position_covariance"] == "full"
    np.testing.assert_array_equal(r.ground.trk_cov[0], [[100.0, 50.0], [50.0, 400.0]])
    # another cut-off and order change the series (the settings do something)
    r2 = replay_file(tmp_path / "h.mcap", n_trials=0, ospa_cutoff_m=500.0, ospa_order=1.0)
    assert r2.summary["truth_scoring"]["series"]["ospa_m"][1] == 500.0


def test_bad_ospa_settings_are_refused(tmp_path):
    with pytest.raises(ValueError, match="ospa_cutoff_m -1"):
        replay_file(_hand_log(tmp_path / "h.mcap"), ospa_cutoff_m=-1.0)
    with pytest.raises(ValueError, match="ospa_order 0.5"):
        replay_file(tmp_path / "h.mcap", ospa_order=0.5)


def test_log_without_truth_replays_with_the_skip_notice(tmp_path, capsys):
    log = _hand_log(tmp_path / "old.mcap", truth=False)
    r = replay_file(log, n_trials=0)
    ts = r.summary["truth_scoring"]
    assert ts == {"available": False, "reason": ts["reason"]}
    assert "no /truth/targets" in ts["reason"]
    assert any("truth scoring (OSPA/GOSPA) skipped" in m for m in r.summary["missing"])
    assert r.ground is None and r.scoring is None
    out = tmp_path / "out"
    assert main(["replay", str(log), "--out", str(out), "--no-progress", "--animate"]) == 0
    text = capsys.readouterr().out
    assert "missing: truth scoring (OSPA/GOSPA) skipped: no /truth/targets" in text
    assert not (out / "ospa.png").exists() and not (out / "tracks_truth.png").exists()
    assert (out / "run.gif").is_file()  # the animation shows what the log holds


@pytest.fixture(scope="module")
def micro(tmp_path_factory):
    """One micro run, its replay, plots and animation (figures caught at savefig)."""
    out = tmp_path_factory.mktemp("truth")
    scn = load_scenario(
        "scenarios/test-small.toml",
        overrides=["run.exploration_epochs=60", "run.closed_loop_epochs=30"],
        seed=3,
    )
    with saved_figures() as figs:
        summary, _ = run_scenario(scn, out, plots=True, min_pair_visits=2, n_draws=10,
                                  scenario_toml=scenario_to_toml(scn))  # fmt: skip
        log = open_run_log(out / "run.mcap")
        res = replay_file(out / "run.mcap", n_trials=0)
        files = plot_replay(res, out / "replay")
        n_run_figs = len(figs)
        anim = animate_replay(log, res, out / "replay", max_frames=12)
    return {"out": out, "summary": summary, "res": res, "files": files, "figs": figs,
            "n_plot_figs": n_run_figs, "anim": anim}  # fmt: skip


def test_micro_run_series_is_finite_bounded_and_equals_the_runs_scoring(micro):
    res, summary = micro["res"], micro["summary"]
    ts = res.summary["truth_scoring"]
    s = {k: np.array(v, dtype=float) for k, v in ts["series"].items()}
    n_epochs = sum(summary["n_epochs"].values())
    assert s["epoch"].size == n_epochs  # every epoch logged its truth
    assert np.all(np.isfinite(s["ospa_m"])) and np.all(np.isfinite(s["gospa_m"]))
    assert np.all((s["ospa_m"] >= 0) & (s["ospa_m"] <= C))
    # GOSPA^p <= c^p/2 (m + n): every point unassigned at worst
    assert np.all(s["gospa_m"] ** 2 <= C**2 / 2 * (s["n_truth"] + s["n_tracks"]) * (1 + 1e-12))
    parts = s["localisation"] + s["missed"] + s["false"]
    np.testing.assert_allclose(parts, s["gospa_m"] ** 2, rtol=1e-9)
    assert s["n_truth"].min() >= 1 and s["n_tracks"].max() >= 1  # a real comparison
    assert ts["stats"] == summary["truth_scoring"]["stats"]  # in memory == from the file
    assert res.summary["run_summary_check"]["checks"]["truth_scoring.stats"]["equal"]


def test_truth_plots_exist_are_non_trivial_and_pass_the_checker(micro):
    out = micro["out"]
    for d in (out, out / "replay"):  # mfrsim run and mfrsim replay both write them
        for name in ("tracks_truth.png", "ospa.png"):
            assert (d / name).stat().st_size > 20_000, d / name
    mine = [(f, p, d) for f, p, d in micro["figs"][: micro["n_plot_figs"]]
            if p.endswith(("tracks_truth.png", "ospa.png"))]  # fmt: skip
    assert len(mine) == 4
    for fig, path, dpi in mine:
        assert problems(fig, dpi) == [], path
    ax = [f for f, p, _ in micro["figs"] if p.endswith("tracks_truth.png")][0].axes[0]
    assert ax.get_aspect() == 1.0 and "km" in ax.get_xlabel()
    assert ax.get_legend() is not None


def test_animation_has_frames_and_each_passes_the_checker(micro):
    path = micro["anim"]
    assert path.name in ("run.gif", "run.mp4") and path.stat().st_size > 50_000
    frames = micro["figs"][micro["n_plot_figs"] :]
    n = frame_rows(micro["res"].ground.n_epochs, max_frames=12).size
    assert 10 <= n <= 12 and len(frames) == n
    for fig, _, dpi in frames[::5]:
        assert problems(fig, dpi) == []
    if path.suffix == ".gif":
        with Image.open(path) as im:
            assert im.n_frames == n and im.size[0] >= 600


def test_frame_rows_keep_the_last_epoch_and_the_frame_cap():
    assert frame_rows(10).tolist() == list(range(10))
    assert frame_rows(10, stride=3).tolist() == [0, 3, 6, 9]
    assert frame_rows(1000, max_frames=7).tolist()[-1] == 999
    assert frame_rows(1000, max_frames=7).size <= 7
    with pytest.raises(ValueError, match="stride 0"):
        frame_rows(10, stride=0)


def test_micro_run_log_without_truth_replays_strict_with_the_notice(micro, tmp_path, capsys):
    """The micro run's log rewritten as an older mfrsim wrote it: no /truth/targets and
    tracks without position_covariance_m2. It replays, --strict passes (nothing was lost),
    truth scoring is skipped with the notice, and the animation falls back to the
    covariance's diagonal."""
    log = open_run_log(micro["out"] / "run.mcap")
    old = tmp_path / "old.mcap"
    meta = {k: v for k, v in log.metadata.items() if k not in ("mfrsim", "scenario", "run_end")}
    with Recorder(old, registry=run_registry(), scenario_toml=log.scenario_toml,
                  seed=log.seed, metadata=meta) as rec:  # fmt: skip
        for m in log.messages:
            if m.topic == "/truth/targets":
                continue
            data = m.data
            if m.topic == "/tracking/tracks":
                data = {**data, "tracks": [{k: v for k, v in t.items()
                                            if k != "position_covariance_m2"}
                                           for t in data["tracks"]]}  # fmt: skip
            rec.write(m.topic, data, t_ns=m.log_time_ns)
    out = tmp_path / "r"
    args = ["replay", str(old), "--out", str(out), "--adversary-trials", "0", "--strict"]
    assert main([*args, "--no-progress", "--animate", "--animate-max-frames", "3"]) == 0
    text = capsys.readouterr().out
    assert "run summary reproduced exactly" in text
    assert "missing: truth scoring (OSPA/GOSPA) skipped: no /truth/targets message" in text
    r = replay_file(old, n_trials=0)
    assert "truth_scoring.stats" not in r.summary["run_summary_check"]["checks"]
    with Image.open(out / "run.gif") as im:
        assert im.n_frames == 3
    h = animation_history(open_run_log(old), r)
    assert h.n_epochs == sum(micro["summary"]["n_epochs"].values())
    assert h.truth_xy.shape == (0, 2)
    assert not h.cov_full and np.all(h.trk_cov[:, 0, 1] == 0.0)
    assert np.all(np.isfinite(h.platform_xy))  # from /control/epoch's platform_position_m
