r"""Replay, part 2: the analyses of a :class:`~sim.replay.tables.LoggedRun`, each through the
pipeline step ``mfrsim run`` used (:mod:`sim.analysis`): the empirical MDP
(:func:`sim.analysis.plans.estimate_mdp`), the Markov test, log det F in every form
(``control.logdet_table``), the adversary's estimates, its error against N, and the
check against the run's own summary.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

import adversary
import control
from sim.analysis.explore import Transitions
from sim.analysis.plans import estimate_mdp, markov_tests
from sim.jsonio import to_json
from sim.replay.tables import LoggedRun

#: credible level `mfrsim run` uses for P (the logged /control/mdp carries its own)
RUN_LEVEL = 0.99


def phase_transitions(cols: dict[str, np.ndarray], *, last_action: str = "zero") -> Transitions:
    """A phase's epoch columns (:func:`sim.replay.tables.epoch_table`) as the pipeline's
    :class:`Transitions` (``last_action``: "zero" for the exploration, "repeat" for the
    closed loop, as ``mfrsim run`` builds them)."""
    return Transitions.from_columns(
        cols["state"],
        cols["action"],
        cols["next_state"],
        cols["sinr_db"],
        cols["resource_cost"],
        last_action=last_action,
    )


def run_state(run: LoggedRun) -> dict[str, Any] | None:
    """The run's state (summary ``state``: sim.analysis.state.StateMap.to_dict) when it has
    features beyond the SINR bin, else None (the states are then bin_map of the bins)."""
    if run.summary is None:
        return None
    st = run.summary["summary"].get("state")
    return st if st and st.get("features") else None


def phase_states(run: LoggedRun, phase: str, tr: Transitions, mdp) -> np.ndarray:
    """x_0..x_n of ``phase`` as the run's controller and adversary saw them: the logged
    state series (a state with features: the SINR bins alone do not give it), else the
    reachable state of each SINR bin (``mdp["bin_map"]``)."""
    st = run_state(run)
    if st is not None:
        x = np.asarray(run.summary["summary"]["series"]["state"][phase], dtype=int)
        if x.size == tr.bins.size:
            return x
        raise ValueError(
            f"the logged {phase} state series has {x.size} states, the epochs {tr.bins.size}"
        )
    return mdp["bin_map"][tr.bins]


def source(run: LoggedRun) -> dict[str, Any]:
    """Where the file came from: package and log format versions, seed, schemas."""
    scn = run.scenario
    meta = run.metadata.get("mfrsim", {})
    try:
        schemas = json.loads(meta.get("schemas", "{}"))
    except ValueError:
        schemas = {}
    return {
        "package_version": run.package_version,
        "log_format_version": meta.get("log_format_version"),
        "seed": run.seed,
        "scenario": None if scn is None else scn.name,
        "scenario_in_metadata": run.scenario_in_metadata,
        "topic_schemas": run.topic_schemas,
        "declared_schemas": schemas,
    }


def phase_info(cols: dict[str, np.ndarray]) -> dict[str, Any]:
    n = int(cols["epoch"].size)
    return {
        "n": n,
        "first_epoch": int(cols["epoch"][0]) if n else None,
        "t_first_s": float(cols["t_s"][0]) if n else None,
        "t_last_s": float(cols["t_s"][-1]) if n else None,
    }


def _counts_from_epochs(ex: dict[str, np.ndarray], bin_map: np.ndarray, X: int, U: int):
    N = np.zeros((U, X, X))
    np.add.at(N, (ex["action"], bin_map[ex["state"]], bin_map[ex["next_state"]]), 1.0)
    return N


def empirical(run: LoggedRun, cfg, missing: list[str]):
    """The empirical MDP: the logged one (checked against the epochs' counts), or re-estimated
    from the recovered exploration epochs by the run's own step (:func:`estimate_mdp`)."""
    scn, labels = run.scenario, run.action_labels
    ex = run.epochs["exploration"]
    keys = (
        "P",
        "P_lower",
        "P_upper",
        "counts",
        "cost",
        "cost_se",
        "bins",
        "bin_map",
        "bin_visits",
        "pair_counts",
    )
    if run.mdp is not None:
        d = run.mdp["mdp"]
        mdp = {k: np.array(d[k], dtype=int if k in ("bins", "bin_map") else float) for k in keys}
        mdp.update(alpha=float(d["alpha"]), level=float(d["level"]), chi=float(d["chi"]))
        X = mdp["bins"].size
        rebuilt = None
        if ex["epoch"].size and run_state(run) is not None:
            x = phase_states(run, "exploration", phase_transitions(ex), mdp)
            rebuilt = np.zeros((len(labels), X, X))
            np.add.at(rebuilt, (ex["action"], x[:-1], x[1:]), 1.0)
        elif ex["epoch"].size:
            rebuilt = _counts_from_epochs(ex, mdp["bin_map"], X, len(labels))
        info = {
            "source": "logged (/control/mdp)",
            "n_exploration_epochs": int(ex["epoch"].size),
            "counts_match_exploration_epochs": (
                None if rebuilt is None else bool(np.array_equal(rebuilt, mdp["counts"]))
            ),
            "P_rebuilt_equals_logged": None,
        }
        if rebuilt is not None and ex["epoch"].size >= 1:
            # P re-estimated from the epochs as `mfrsim run` does (adversary.estimate_bayes).
            # Equal values; it is then used instead of the logged copy because the run's
            # log det F was computed on this array, and numpy's sums over it follow its
            # memory layout: the last bit of a log det can depend on it.
            tr = phase_transitions(ex)
            est = adversary.estimate_bayes(
                adversary.Trajectory(phase_states(run, "exploration", tr, mdp), tr.actions),
                X,
                len(labels),
                prior=adversary.DirichletPrior(P=mdp["alpha"]),
                level=mdp["level"],
            )
            same = bool(est.P.shape == mdp["P"].shape and np.array_equal(est.P, mdp["P"]))
            info["P_rebuilt_equals_logged"] = same
            if same:
                mdp["P"] = est.P
    else:
        missing.append("/control/mdp (the empirical MDP) was not recovered")
        if scn is None or ex["epoch"].size < 2:
            return None, {
                "source": None,
                "reason": "no /control/mdp and "
                + ("no scenario metadata" if scn is None else "fewer than 2 exploration epochs"),
            }
        try:
            emp = estimate_mdp(
                phase_transitions(ex),
                scn.control,
                level=RUN_LEVEL,
                min_pair_visits=cfg.min_pair_visits,
            )
        except ValueError as exc:
            return None, {"source": None, "reason": f"re-estimation failed: {exc}"}
        d = emp.to_dict()
        mdp = {k: np.array(d[k], dtype=int if k in ("bins", "bin_map") else float) for k in keys}
        mdp.update(alpha=emp.alpha, level=emp.level, chi=emp.chi)
        info = {
            "source": "re-estimated from the recovered exploration epochs",
            "n_exploration_epochs": int(ex["epoch"].size),
            "min_pair_visits": cfg.min_pair_visits,
            "counts_match_exploration_epochs": True,
        }
    info.update(
        {k: mdp[k] for k in keys},
        alpha=mdp["alpha"],
        level=mdp["level"],
        chi=mdp["chi"],
        n_states=int(mdp["bins"].size),
        min_pair_count=int(mdp["pair_counts"].min()),
    )
    return mdp, info


def markov(run: LoggedRun, mdp) -> dict[str, Any]:
    """The order-1 against order-2 G test recomputed from the exploration epochs (the run's
    step, :func:`markov_tests`), beside the logged one."""
    logged = run.mdp.get("markov_test") if run.mdp is not None else None
    ex = run.epochs["exploration"]
    if mdp is None or ex["epoch"].size < 2:
        return {"recomputed": None, "logged": logged, "equal": None}
    tr = phase_transitions(ex)
    X, U = int(mdp["bins"].size), len(run.action_labels)
    if run_state(run) is not None:  # the state's own sequence (bin_map is its SINR view)
        x = phase_states(run, "exploration", tr, mdp)
        mt = control.markov_order_test(x, tr.actions, X, U).to_dict()
    else:
        mt = markov_tests(tr, mdp["bin_map"], X, U)["order"].to_dict()
    return {
        "recomputed": mt,
        "logged": logged,
        "equal": None if logged is None else to_json(mt) == logged,
    }


def plans_of(run: LoggedRun, mdp, missing: list[str]):
    """The logged plans with log det F in every form recomputed on the logged P."""
    plans: dict[str, dict[str, Any]] = {}
    info: dict[str, Any] = {}
    for r in run.plans:
        kind = r["kind"]
        pol, occ = np.array(r["policy"], dtype=float), np.array(r["occupation"], dtype=float)
        plans[kind] = {
            "policy": pol,
            "occupation": occ,
            "average_cost": r.get("average_cost"),
            "bins": r.get("bins"),
        }
        entry: dict[str, Any] = {
            "policy": pol,
            "occupation": occ,
            "average_cost": r.get("average_cost"),
            "logdet_logged": r.get("logdet"),
            "info": r.get("info"),
        }
        if mdp is not None and mdp["P"].shape[1:] == (occ.shape[0],) * 2:
            ld = control.logdet_table(occ, mdp["P"])
            entry["logdet"] = ld
            entry["logdet_equal_logged"] = (
                None if r.get("logdet") is None else to_json(ld) == r["logdet"]
            )
            entry["deterministic"] = bool(np.all((pol < 1e-9) | (pol > 1 - 1e-9)))
        info[kind] = entry
    if "masked" not in plans:
        missing.append("/control/plan 'masked' (the plan the adversary watches) was not recovered")
    return plans, info


#: (name, path in the replay summary, path in the run summary)
_RUN_CHECKS = (
    ("empirical_mdp.counts", ("empirical_mdp", "counts"), ("empirical_mdp", "counts")),
    ("empirical_mdp.P", ("empirical_mdp", "P"), ("empirical_mdp", "P")),
    (
        "markov_test.statistic",
        ("markov_test", "recomputed", "statistic"),
        ("markov_test", "statistic"),
    ),
    ("adversary_estimate.policy", ("adversary", "mle", "policy"), ("adversary_estimate", "policy")),
    ("adversary_estimate.P", ("adversary", "mle", "P"), ("adversary_estimate", "P")),
    (
        "adversary_estimate.n_samples",
        ("adversary", "n_samples"),
        ("adversary_estimate", "n_samples"),
    ),
    (
        "realised.adversary_tv_policy",
        ("adversary", "mle", "error_uniform", "tv_policy"),
        ("realised", "adversary_tv_policy"),
    ),
    (
        "realised.adversary_tv_P",
        ("adversary", "mle", "error_uniform", "tv_P"),
        ("realised", "adversary_tv_P"),
    ),
    ("realised.cost", ("closed_loop", "cost"), ("realised", "cost")),
    ("realised.occupation", ("closed_loop", "occupation"), ("realised", "occupation")),
)


def _get(d: Any, path: tuple[str, ...]) -> Any:
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def check_run_summary(run_log: LoggedRun, summary: dict) -> dict[str, Any]:
    """The replay's numbers against the run's own summary (/run/summary), exactly."""
    if run_log.summary is None:
        return {"available": False, "reason": "/run/summary was not recovered"}
    run = run_log.summary["summary"]
    mine = to_json(summary)
    checks = {}
    paths = list(_RUN_CHECKS)
    for kind in ("unmasked", "masked"):
        for name in control.FISHER_FORMS:
            paths.append(
                (
                    f"plans.{kind}.logdet.{name}",
                    ("plans", kind, "logdet", name),
                    ("plans", kind, "logdet", name),
                )
            )
    ts_run, ts_mine = run.get("truth_scoring"), mine.get("truth_scoring") or {}
    if ts_run is not None and ts_mine.get("available"):  # runs before truth scoring lack it
        if (ts_run["cutoff_m"], ts_run["order"]) == (ts_mine["cutoff_m"], ts_mine["order"]):
            paths.append(
                ("truth_scoring.stats", ("truth_scoring", "stats"), ("truth_scoring", "stats"))
            )
    for name, p_mine, p_run in paths:
        a, b = _get(mine, p_mine), _get(run, p_run)
        checks[name] = {"replay": a, "run": b, "equal": a is not None and a == b}
    return {
        "available": True,
        "checks": checks,
        "all_equal": all(c["equal"] for c in checks.values()),
    }
