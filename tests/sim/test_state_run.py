"""The data-chosen state on ``mfrsim run``'s path (issue 17, sim.analysis.state).

One micro run of test-small with a fixed two-feature state (shared by the assertions): the
closed loop's controller acts on the same states the summary reports (a spy on
StateMap.state_after), every (state, action) pair of the MDP has its min_pair_visits
transitions, the MDP's counts are the counts of the reported state sequence, and the state,
its tests and the prior comparison are in summary.json and in the log's /run/summary.
The rectangle merging of rare states and the loud warning of a rejected state are checked on
synthetic sequences with a known answer."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim import load_scenario
from sim.analysis.checks import state_warnings
from sim.analysis.run import run_scenario
from sim.analysis.state import StateMap, _merge_rectangles, design_state
from sim.log.reader import load_log
from sim.scenario.fields import ConfigError
from sim.scenario.model import StateSection

MICRO = [
    "control.n_states=3",
    "run.exploration_epochs=80",
    "run.closed_loop_epochs=20",
    "run.min_pair_visits=2",
    'control.state.select="fixed"',
    'control.state.features=["previous_mode", "closing"]',
]


@pytest.fixture(scope="module")
def micro(tmp_path_factory):
    used: list[int] = []
    orig = StateMap.state_after

    def spy(self, prev, rec):
        x = orig(self, prev, rec)
        used.append(x)
        return x

    StateMap.state_after = spy
    try:
        out = tmp_path_factory.mktemp("state_run")
        scn = load_scenario("scenarios/test-small.toml", overrides=MICRO)
        s, _ = run_scenario(scn, out, n_draws=5, plots=False)
    finally:
        StateMap.state_after = orig
    return s, used, out


def test_the_controller_acts_on_the_reported_states(micro):
    s, used, _ = micro
    cl = s["series"]["state"]["closed_loop"]
    assert len(cl) == s["n_epochs"]["closed_loop"] + 1
    assert used == cl[:-1]  # x_0..x_{n-1} chose u_0..u_{n-1}


def test_the_mdp_is_estimated_on_the_reported_state_sequence(micro):
    s, _, _ = micro
    x = np.array(s["series"]["state"]["exploration"])
    u = np.array(s["series"]["action"]["exploration"])
    X = s["state"]["n_states"]
    N = np.zeros((len(s["action_labels"]), X, X))
    np.add.at(N, (u, x[:-1], x[1:]), 1)
    assert np.array_equal(N, np.array(s["empirical_mdp"]["counts"]))
    assert s["min_pair_count"] >= s["min_pair_visits"]
    # each state's SINR bin is a reachable bin; features given, none selected
    assert set(s["state"]["state_bin"]) <= set(range(3))
    assert s["state"]["select"] == "fixed"
    assert s["state"]["features"] == ["previous_mode", "closing"]


def test_the_state_and_its_tests_are_in_the_summary_and_the_log(micro):
    s, _, out = micro
    st = json.loads((out / "summary.json").read_text())["state"]
    m = st["markov"]
    assert 0 < m["bootstrap_p"] <= 1 and m["n_sims"] == 199
    assert m["joint"]["n_transitions"] == s["n_epochs"]["exploration"] - 1
    assert st["prior_comparison"]["better"] in ("symmetric", "support")
    assert st["design"]["candidates"] == ["previous_mode", "closing"]
    logged = load_log(out / "run.mcap").records("/run/summary")[-1]["summary"]["state"]
    assert logged["table"] == st["table"] and logged["markov"] == st["markov"]


def _second_order(rng, n=3000):
    """A SINR-bin sequence that is second order: s_{k+1} repeats s_{k-1} w.p. 0.8."""
    s = np.zeros(n + 1, dtype=int)
    s[1] = 1
    for k in range(1, n):
        s[k + 1] = s[k - 1] if rng.random() < 0.8 else rng.integers(3)
    return s


def test_a_rejected_fixed_state_is_reported_loudly():
    rng = np.random.default_rng(3)
    s = _second_order(rng)
    u = rng.integers(2, size=s.size)
    smap = design_state(
        s,
        u,
        {},
        StateSection("fixed", ()),
        n_bins=3,
        action_labels=("a", "b"),
        min_pair_visits=50,
        rng=rng,
    )
    assert smap.markov["bootstrap_p"] == pytest.approx(1 / 200)  # smallest resolvable
    (w,) = state_warnings(smap)
    assert w.code == "state_not_markov" and not w.fails and "not Markov" in w.message


def _rectangle_chain(rng, n=6000):
    """Cores 0-2 x a level l (kept w.p. 0.9); the next core's law depends on (core, l) only
    through l at core 2 and not at all at cores 0-1, so (core 1, l) and (core 2, l) differ
    and (core 0, l = 1), visited rarely, is like (core 1, l = 1), not like (core 0, l = 0)."""
    law = {  # (core, level) -> next-core law
        (0, 0): [0.2, 0.6, 0.2],
        (1, 0): [0.2, 0.6, 0.2],
        (2, 0): [0.1, 0.3, 0.6],
        (0, 1): [0.05, 0.15, 0.8],
        (1, 1): [0.05, 0.15, 0.8],
        (2, 1): [0.05, 0.15, 0.8],
    }
    c, lv = np.zeros(n + 1, dtype=int), np.zeros(n + 1, dtype=int)
    c[0] = 1
    for k in range(n):
        lv[k + 1] = lv[k] if rng.random() < 0.9 else 1 - lv[k]
        c[k + 1] = rng.choice(3, p=law[(int(c[k]), int(lv[k + 1]))])
    return c, lv


def test_a_rare_state_joins_the_alike_state_of_its_level_in_the_adjacent_bin():
    rng = np.random.default_rng(5)
    core, lv = _rectangle_chain(rng)
    acts = rng.integers(2, size=core.size)
    lump = np.arange(6)  # product (core, level) = 2 core + level, every one its own state
    x = lump[2 * core + lv]
    pairs = np.zeros((6, 2), dtype=int)
    np.add.at(pairs, (x[:-1], acts[:-1]), 1)
    threshold = int(pairs[1].min()) + 1  # (core 0, level 1) alone is short
    assert np.all(np.delete(pairs, 1, axis=0) >= threshold)
    to = _merge_rectangles(x, acts, lump, 3, 2, threshold)
    # (0, 1) merged into (1, 1): a rectangle over cores 0-1 at level 1; level 0 kept apart
    assert to[1] == to[3] and len(set(to.tolist())) == 5
    assert to[0] != to[1] and to[2] != to[3]
    final = np.zeros((5, 2), dtype=int)
    np.add.at(final, (to[x[:-1]], acts[:-1]), 1)
    assert final.min() >= threshold


def test_rare_states_merge_until_every_pair_has_its_visits():
    # core 0: blocks 0 (level 0), 1 (level 1); core 1: blocks 2, 3, 4 (levels 0, 1, 2)
    lumped = np.array([0] * 40 + [1] * 6 + [2] * 30 + [3] * 3 + [4] * 12)
    acts = np.arange(lumped.size) % 2
    lump = np.array([0, 1, -1, 2, 3, 4])  # 2 cores x 3 levels
    to = _merge_rectangles(lumped, acts, lump, 2, 2, threshold=5)
    # block 3 (1-2 tries) joins block 1, level 1 in the adjacent core (a rectangle); still
    # short and no level-1 state left, it is folded into a state of its cores (block 4)
    assert to.tolist() == [0, 1, 2, 1, 1]
    pairs = np.zeros((int(to.max()) + 1, 2))
    np.add.at(pairs, (to[lumped[:-1]], acts[:-1]), 1)
    assert pairs.min() >= 5


def test_auto_needs_a_candidate():
    with pytest.raises(ConfigError, match="features"):
        load_scenario(
            "scenarios/test-small.toml",
            overrides=['control.state.select="auto"', "control.state.features=[]"],
        )


def test_replay_observes_the_state_the_radar_used(micro):
    from sim.replay.replay import replay_file

    s, _, out = micro
    r = replay_file(out / "run.mcap")
    assert r.trajectory.states.tolist() == s["series"]["state"]["closed_loop"]
    assert r.summary["empirical_mdp"]["counts_match_exploration_epochs"] is True
    assert r.summary["markov_test"]["equal"] is True
    assert r.summary["state"]["table"] == s["state"]["table"]
    assert r.summary["run_summary_check"]["all_equal"] is True


def test_balanced_exploration_tries_the_actions_alike_in_every_cell():
    from sim.engine import Engine

    scn = load_scenario("scenarios/test-small.toml", overrides=["control.n_states=3"])
    eng = Engine(scn)
    warm = eng.warm_up(4)
    recs = eng.explore(120, rule="balanced")
    U = eng.n_actions
    tries = np.zeros((3, U, U), dtype=int)  # (SINR bin, previous action, action)
    prev = warm[-1].action
    for r in recs:
        tries[r.state_bin, prev, r.action] += 1
        prev = r.action
    seen = tries.sum(axis=2) > 0
    spread = tries.max(axis=2) - tries.min(axis=2)
    assert seen.sum() >= 4 and np.all(spread[seen] <= 1)
