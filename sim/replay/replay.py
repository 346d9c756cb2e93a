r"""``mfrsim replay``: rebuild a run from its MCAP alone and measure the adversary (DESIGN §6-§7).

From the file (complete or truncated; :mod:`sim.replay.tables`), with no scenario file and no
network:

1. the **span** recovered: simulation time of the last message, messages per topic, bytes;
2. the **state-action trajectory** of every phase (/control/epoch), the detections and
   tracks in the platform frame;
3. the **empirical MDP**: the logged /control/mdp (P, credible intervals, c, counts),
   checked against the counts rebuilt from the exploration epochs; if it was not
   recovered, re-estimated from the recovered exploration epochs with
   :func:`sim.analysis.empirical.estimate_empirical_mdp` and the scenario metadata's prior and chi;
   the Markov-order G test recomputed from the epochs;
4. the **Fisher information** of each logged plan (/control/plan): log det F in every
   form of :data:`sim.analysis.run.LOGDET_FORMS` (eq:detFIM, the exact A form and the structured
   blocks of control.fisher) on the logged occupation and the logged P, against the
   logged values;
5. the **adversary**: it observes the closed-loop y_k = (x_k, u_k) (x_k the reachable
   state of the SINR bin, as in `mfrsim run`) and estimates the plan and P by the count
   MLE (eq:MLE) and the Dirichlet posterior (``adversary.dirichlet_prior``); errors
   (total variation summed over rows, unvisited rows scored "uniform" and "exclude")
   against the radar's own model: the empirical P and the logged masked plan;
6. the adversary's **error against N**: on the first N observed epochs (one realisation),
   and by Monte Carlo (:func:`adversary.error_curve`, the MLE on chains drawn from the
   empirical MDP under the masked plan) with the Cramér-Rao prediction (eq:CRB);
7. a **check against the run's own summary** (/run/summary) where it was recovered.

:func:`replay_log` returns a :class:`ReplayResult`; its ``summary`` holds results only (no
times, no paths) and depends only on the file's content and the settings, so one file
gives one byte-identical ``replay.json`` (:func:`write_summary`). Everything the file did
not hold is listed in ``summary["missing"]``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import adversary
import control

from sim.analysis.empirical import c_rho, estimate_empirical_mdp, markov_order_test, prior_alpha
from sim.log.reader import RunLog
from sim.replay.tables import (
    PHASES,
    ReplayError,
    SceneTable,
    Span,
    epoch_table,
    open_run_log,
    recovered_span,
    scene_table,
    state_sequence,
)
from sim.analysis.run import LOGDET_FORMS
from sim.scenario.model import AdversarySection

REPLAY_VERSION = 1
#: second entry of the Monte Carlo seed: SeedSequence([run seed, REPLAY_STREAM])
REPLAY_STREAM = 0x7265706C
#: credible level `mfrsim run` uses for P (the logged /control/mdp carries its own)
RUN_LEVEL = 0.99


@dataclass(frozen=True)
class ReplaySettings:
    """Settings of a replay (keyword-only in :func:`replay_log`).

    sample_sizes : adversary sample sizes N (epochs) for the error curves; None takes the
        scenario metadata's ``adversary.sample_sizes`` (or the scenario default).
    n_trials : Monte Carlo runs per N; None takes ``adversary.n_trials``; 0 skips the
        Monte Carlo (the observed-prefix errors are still computed).
    seed : seed of the Monte Carlo; None takes the run's seed (0 if not logged).
    min_pair_visits : for re-estimating the empirical MDP when /control/mdp was not
        recovered (`mfrsim run`'s default 50; not logged by the run).
    bayes_level : credible level of the adversary's Bayesian intervals.
    sinr_noise_db, action_confusion : the misreading adversary (:mod:`sim.replay.observe`);
        None takes the scenario metadata's ``adversary`` values (0 = reads exactly).
    """

    sample_sizes: tuple[int, ...] | None = None
    n_trials: int | None = None
    seed: int | None = None
    min_pair_visits: int = 50
    bayes_level: float = 0.95
    sinr_noise_db: float | None = None
    action_confusion: float | None = None

    def __post_init__(self) -> None:
        if self.sinr_noise_db is not None and not (0.0 <= self.sinr_noise_db < math.inf):
            raise ValueError(f"ReplaySettings: sinr_noise_db {self.sinr_noise_db!r} must be "
                             "a finite number >= 0")
        if self.action_confusion is not None and not 0.0 <= self.action_confusion <= 1.0:
            raise ValueError(f"ReplaySettings: action_confusion {self.action_confusion!r} "
                             "must be in [0, 1]")
        if self.sample_sizes is not None:
            s = tuple(int(n) for n in self.sample_sizes)
            if not s or min(s) < 1 or any(np.diff(s) <= 0):
                raise ValueError(f"ReplaySettings: sample_sizes {list(self.sample_sizes)!r} "
                                 "must be strictly increasing integers >= 1")
            object.__setattr__(self, "sample_sizes", s)
        if self.n_trials is not None and (isinstance(self.n_trials, bool)
                                          or int(self.n_trials) != self.n_trials
                                          or self.n_trials < 0):
            raise ValueError(f"ReplaySettings: n_trials {self.n_trials!r} must be an int >= 0")
        if int(self.min_pair_visits) != self.min_pair_visits or self.min_pair_visits < 1:
            raise ValueError(f"ReplaySettings: min_pair_visits {self.min_pair_visits!r} "
                             "must be an int >= 1")
        if not 0.0 < self.bayes_level < 1.0:
            raise ValueError(f"ReplaySettings: bayes_level {self.bayes_level!r} must be in (0, 1)")


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What :func:`replay_log` rebuilt.

    summary : JSON-ready dict (results only); span : :class:`Span`
    epochs : {phase: columns} (:func:`sim.replay.tables.epoch_table`); scene : SceneTable
    mdp : {"P", "P_lower", "P_upper", "counts", "cost", "bins", "bin_map"} arrays or None
    plans : {kind: {"policy" (X, U), "occupation" (X, U), ...}}
    trajectory : the adversary's Trajectory (closed loop) or None
    estimates : {"mle": Estimate, "bayes": Estimate}; curves : {component: ErrorCurve}
    observed_error : {"n": (K,), "policy": (K,), "P": (K,)} prefix TV sums ("uniform")
    """

    summary: dict[str, Any]
    span: Span
    epochs: dict[str, dict[str, np.ndarray]]
    scene: SceneTable
    action_labels: tuple[str, ...]
    mdp: dict[str, np.ndarray] | None
    plans: dict[str, dict[str, Any]]
    trajectory: adversary.Trajectory | None
    estimates: dict[str, adversary.Estimate] = field(default_factory=dict)
    curves: dict[str, adversary.ErrorCurve] = field(default_factory=dict)
    observed_error: dict[str, np.ndarray] | None = None


def jsonable(x: Any) -> Any:
    """Plain JSON types; non-finite floats as "inf"/"-inf" and NaN as None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def replay_file(path: str | Path, **settings: Any) -> ReplayResult:
    """Open ``path`` (:func:`sim.replay.tables.open_run_log`) and :func:`replay_log` it."""
    return replay_log(open_run_log(path), **settings)


def replay_log(log: RunLog, **settings: Any) -> ReplayResult:
    """Rebuild the run in ``log`` and measure the adversary (module docstring).

    settings : the fields of :class:`ReplaySettings` (keyword-only).
    """
    cfg = ReplaySettings(**settings)
    span = recovered_span(log)
    missing: list[str] = []
    scn, scn_note = _scenario(log)
    if scn is None:
        missing.append(f"scenario metadata ({scn_note}): defaults used for the adversary's "
                       "sample sizes, trials and prior; tracks left in the global frame")
    adv_cfg = scn.adversary if scn is not None else AdversarySection()
    epochs = epoch_table(log)
    if not any(epochs[ph]["epoch"].size for ph in PHASES):
        missing.append("/control/epoch: no epoch recovered")
    labels = _action_labels(log, scn, epochs)
    U = len(labels)

    times = {int(k): float(t) for ph in PHASES
             for k, t in zip(epochs[ph]["epoch"], epochs[ph]["t_s"], strict=True)}
    vp = float(scn.platform.velocity_mps) if scn is not None else None
    scene = scene_table(log, times, vp)

    mdp, mdp_info = _empirical(log, scn, epochs, labels, cfg, missing)
    markov = _markov(log, epochs, mdp, U)
    plans, plans_info = _plans(log, mdp, missing)

    traj = None
    estimates: dict[str, adversary.Estimate] = {}
    adv_info: dict[str, Any] = {"available": False}
    closed: dict[str, Any] = {"n_epochs": int(epochs["closed_loop"]["epoch"].size)}
    cl = epochs["closed_loop"]
    masked = plans.get("masked")
    if mdp is None or cl["epoch"].size == 0:
        adv_info["reason"] = ("no empirical MDP (states of the closed loop unknown)"
                              if mdp is None else "no closed-loop epoch recovered")
        missing.append(f"adversary: {adv_info['reason']}")
    else:
        bins_seq, acts = state_sequence(cl, last_action="repeat")
        states = mdp["bin_map"][bins_seq]
        traj = adversary.Trajectory(states, acts)
        X = mdp["P"].shape[1]
        cost_k = c_rho(cl["sinr_db"], mdp["chi"]) * cl["resource_cost"]
        occ = np.zeros((X, U))
        np.add.at(occ, (states[:-1], acts[:-1]), 1.0)
        closed.update(occupation=occ / max(states.size - 1, 1), cost=float(np.mean(cost_k)),
                      states=states, actions=acts,
                      t_first_s=float(cl["t_s"][0]), t_last_s=float(cl["t_s"][-1]))
        estimates, adv_info = _adversary(log, traj, mdp, masked, adv_cfg, cfg, X, U)
        noisy, noisy_est = _noisy_adversary(epochs, bins_seq, traj, mdp, masked, scn, adv_cfg,
                                            cfg, log, X, U)
        adv_info["misreading"] = noisy
        estimates.update(noisy_est)
    curves, observed, curve_info = _error_vs_n(log, traj, mdp, masked, adv_cfg, cfg, missing)

    summary: dict[str, Any] = {
        "replay_version": REPLAY_VERSION,
        "source": _source(log, scn),
        "complete": span.complete,
        "holds_up_to_s": span.last_time_s,
        "span": span.to_dict(),
        "epochs": {ph: _phase_info(epochs[ph]) for ph in PHASES},
        "action_labels": list(labels),
        "state_grid": (None if scn is None else {
            "n_bins": scn.control.n_states, "lo_db": scn.control.sinr_min_db,
            "hi_db": scn.control.sinr_max_db}),
        "series": {ph: {"t_s": epochs[ph]["t_s"], "sinr_db": epochs[ph]["sinr_db"],
                        "state": epochs[ph]["state"], "action": epochs[ph]["action"]}
                   for ph in PHASES},
        "empirical_mdp": mdp_info,
        "markov_test": markov,
        "plans": plans_info,
        "closed_loop": closed,
        "adversary": adv_info,
        "error_vs_n": curve_info,
        "scene": scene.to_dict(),
    }
    summary["run_summary_check"] = _check_run_summary(log, summary, mdp_info)
    if not summary["run_summary_check"]["available"]:
        missing.append("/run/summary (the run's own numbers) was not recovered: nothing to "
                       "check the replay against")
    summary["missing"] = missing
    summary = jsonable(summary)
    return ReplayResult(summary=summary, span=span, epochs=epochs, scene=scene,
                        action_labels=labels, mdp=mdp, plans=plans, trajectory=traj,
                        estimates=estimates, curves=curves, observed_error=observed)


def write_summary(result: ReplayResult, out_dir: str | Path) -> Path:
    """Write ``replay.json`` (sorted keys; same file and settings -> same bytes)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f = out / "replay.json"
    f.write_text(json.dumps(result.summary, indent=1, sort_keys=True, allow_nan=False) + "\n")
    return f


# ----------------------------------------------------------------------------- pieces
def _scenario(log: RunLog):
    if log.scenario_toml is None:
        return None, "no 'scenario' metadata record"
    try:
        return log.scenario(), ""
    except Exception as exc:  # noqa: BLE001 - a log from another version: say so, go on
        return None, f"scenario metadata does not parse: {type(exc).__name__}: {exc}"


def _source(log: RunLog, scn) -> dict[str, Any]:
    meta = log.metadata.get("mfrsim", {})
    try:
        schemas = json.loads(meta.get("schemas", "{}"))
    except ValueError:
        schemas = {}
    return {"package_version": log.package_version,
            "log_format_version": meta.get("log_format_version"), "seed": log.seed,
            "scenario": None if scn is None else scn.name,
            "scenario_in_metadata": log.scenario_toml is not None,
            "topic_schemas": {t: i.schema_name for t, i in sorted(log.topics.items())},
            "declared_schemas": schemas}


def _action_labels(log: RunLog, scn, epochs) -> tuple[str, ...]:
    rec = log.records("/control/mdp")
    if rec:
        return tuple(rec[-1]["mdp"]["action_labels"])
    if scn is not None:
        return tuple(scn.control.actions)
    seen: dict[int, str] = {}
    for r in log.records("/control/epoch"):
        seen.setdefault(int(r["action"]), r.get("action_label", f"u{r['action']}"))
    U = max(seen, default=-1) + 1
    return tuple(seen.get(u, f"u{u}") for u in range(U))


def _phase_info(cols: dict[str, np.ndarray]) -> dict[str, Any]:
    n = int(cols["epoch"].size)
    return {"n": n, "first_epoch": int(cols["epoch"][0]) if n else None,
            "t_first_s": float(cols["t_s"][0]) if n else None,
            "t_last_s": float(cols["t_s"][-1]) if n else None}


def _counts_from_epochs(ex: dict[str, np.ndarray], bin_map: np.ndarray, X: int, U: int):
    N = np.zeros((U, X, X))
    np.add.at(N, (ex["action"], bin_map[ex["state"]], bin_map[ex["next_state"]]), 1.0)
    return N


def _empirical(log: RunLog, scn, epochs, labels, cfg: ReplaySettings, missing: list[str]):
    ex = epochs["exploration"]
    rec = log.records("/control/mdp")
    keys = ("P", "P_lower", "P_upper", "counts", "cost", "cost_se", "bins", "bin_map",
            "bin_visits", "pair_counts")
    if rec:
        d = rec[-1]["mdp"]
        mdp = {k: np.array(d[k], dtype=int if k in ("bins", "bin_map") else float)
               for k in keys}
        mdp.update(alpha=float(d["alpha"]), level=float(d["level"]), chi=float(d["chi"]))
        X = mdp["bins"].size
        rebuilt = _counts_from_epochs(ex, mdp["bin_map"], X, len(labels)) if ex[
            "epoch"].size else None
        info = {"source": "logged (/control/mdp)", "n_exploration_epochs": int(ex["epoch"].size),
                "counts_match_exploration_epochs": (None if rebuilt is None else
                                                    bool(np.array_equal(rebuilt,
                                                                        mdp["counts"]))),
                "P_rebuilt_equals_logged": None}
        if rebuilt is not None and ex["epoch"].size >= 1:
            # P re-estimated from the epochs as `mfrsim run` does (adversary.estimate_bayes).
            # Equal values; it is then used instead of the logged copy because the run's
            # log det F was computed on this array, and numpy's sums over it follow its
            # memory layout: the last bit of a log det can depend on it.
            bins_seq, acts = state_sequence(ex, last_action="zero")
            est = adversary.estimate_bayes(
                adversary.Trajectory(mdp["bin_map"][bins_seq], acts), X, len(labels),
                prior=adversary.DirichletPrior(P=mdp["alpha"]), level=mdp["level"])
            same = bool(est.P.shape == mdp["P"].shape and np.array_equal(est.P, mdp["P"]))
            info["P_rebuilt_equals_logged"] = same
            if same:
                mdp["P"] = est.P
    else:
        missing.append("/control/mdp (the empirical MDP) was not recovered")
        if scn is None or ex["epoch"].size < 2:
            return None, {"source": None, "reason": "no /control/mdp and "
                          + ("no scenario metadata" if scn is None else
                             "fewer than 2 exploration epochs")}
        bins_seq, acts = state_sequence(ex, last_action="zero")
        try:
            emp = estimate_empirical_mdp(
                bins_seq, acts, ex["sinr_db"], ex["resource_cost"],
                n_bins=scn.control.n_states, action_labels=labels,
                alpha=prior_alpha(scn.control), level=RUN_LEVEL, chi=scn.control.chi_db,
                fallback_alpha=scn.control.dirichlet_prior,
                min_pair_visits=cfg.min_pair_visits)
        except ValueError as exc:
            return None, {"source": None, "reason": f"re-estimation failed: {exc}"}
        d = emp.to_dict()
        mdp = {k: np.array(d[k], dtype=int if k in ("bins", "bin_map") else float)
               for k in keys}
        mdp.update(alpha=emp.alpha, level=emp.level, chi=emp.chi)
        info = {"source": "re-estimated from the recovered exploration epochs",
                "n_exploration_epochs": int(ex["epoch"].size),
                "min_pair_visits": cfg.min_pair_visits,
                "counts_match_exploration_epochs": True}
    info.update({k: mdp[k] for k in keys}, alpha=mdp["alpha"], level=mdp["level"],
                chi=mdp["chi"], n_states=int(mdp["bins"].size),
                min_pair_count=int(mdp["pair_counts"].min()))
    return mdp, info


def _markov(log: RunLog, epochs, mdp, U: int) -> dict[str, Any]:
    rec = log.records("/control/mdp")
    logged = rec[-1].get("markov_test") if rec else None
    ex = epochs["exploration"]
    if mdp is None or ex["epoch"].size < 2:
        return {"recomputed": None, "logged": logged, "equal": None}
    bins_seq, acts = state_sequence(ex, last_action="zero")
    mt = markov_order_test(mdp["bin_map"][bins_seq], acts, int(mdp["bins"].size), U).to_dict()
    return {"recomputed": mt, "logged": logged,
            "equal": None if logged is None else jsonable(mt) == logged}


def logdet_all(pi: np.ndarray, P: np.ndarray) -> dict[str, float]:
    """log det F per sample of plan ``pi`` (X, U) under P (U, X, X) in every form of
    :data:`sim.analysis.run.LOGDET_FORMS` (control.fisher.logdet; +-inf where the form diverges)."""
    return {name: float(control.fisher.logdet(pi, P, form, block, check=False))
            for name, form, block in LOGDET_FORMS}


def _plans(log: RunLog, mdp, missing: list[str]):
    plans: dict[str, dict[str, Any]] = {}
    info: dict[str, Any] = {}
    for r in log.records("/control/plan"):
        kind = r["kind"]
        pol, occ = np.array(r["policy"], dtype=float), np.array(r["occupation"], dtype=float)
        plans[kind] = {"policy": pol, "occupation": occ, "average_cost": r.get("average_cost"),
                       "bins": r.get("bins")}
        entry: dict[str, Any] = {"policy": pol, "occupation": occ,
                                 "average_cost": r.get("average_cost"),
                                 "logdet_logged": r.get("logdet"), "info": r.get("info")}
        if mdp is not None and mdp["P"].shape[1:] == (occ.shape[0],) * 2:
            ld = logdet_all(occ, mdp["P"])
            entry["logdet"] = ld
            entry["logdet_equal_logged"] = (None if r.get("logdet") is None
                                            else jsonable(ld) == r["logdet"])
            entry["deterministic"] = bool(np.all((pol < 1e-9) | (pol > 1 - 1e-9)))
        info[kind] = entry
    if "masked" not in plans:
        missing.append("/control/plan 'masked' (the plan the adversary watches) was not "
                       "recovered")
    return plans, info


def _est_dict(est: adversary.Estimate, truth, with_iv: bool) -> dict[str, Any]:
    d: dict[str, Any] = {"policy": est.policy, "P": est.P, "occupation": est.occupation,
                         "n_transitions": est.n_transitions,
                         "unvisited_rows_A": int(np.sum(est.A_row_counts == 0)),
                         "unvisited_states": int(np.sum(est.policy_row_counts == 0))}
    if with_iv and est.intervals is not None:
        d["policy_interval"] = est.intervals["policy"]
        d["P_interval"] = est.intervals["P"]
        d["credible_level"] = est.credible_level
        d["prior"] = est.prior
    if truth is not None:
        for conv in ("uniform", "exclude"):
            e = adversary.estimation_error(est, truth, conv)
            d[f"error_{conv}"] = {"tv_policy": e.policy.tv_sum, "tv_P": e.P.tv_sum,
                                  "tv_A": e.A.tv_sum, "unvisited_P_rows": e.P.n_unvisited,
                                  "unvisited_policy_rows": e.policy.n_unvisited}
    return d


def _adversary(log: RunLog, traj, mdp, masked, adv_cfg, cfg: ReplaySettings, X: int, U: int):
    mle = adversary.estimate_mle(traj, X, U)
    bayes = adversary.estimate_bayes(traj, X, U, prior=adv_cfg.dirichlet_prior,
                                     level=cfg.bayes_level)
    truth = None
    if masked is not None and masked["policy"].shape == (X, U):
        truth = adversary.TrueModel(mdp["P"], masked["policy"])
    info: dict[str, Any] = {
        "available": True, "n_samples": int(traj.states.size - 1),
        "scenario_estimator": adv_cfg.estimator,
        "observes": "closed-loop (x_k, u_k), x_k the reachable state of the SINR bin",
        "truth": ("empirical P (posterior mean) and the logged masked plan"
                  if truth is not None else None),
        "mle": _est_dict(mle, truth, False), "bayes": _est_dict(bayes, truth, True)}
    rec = log.records("/adversary/estimate")
    if rec:
        lg = rec[-1]
        info["logged"] = {
            "n_samples": lg.get("n_samples"),
            "n_samples_equal": lg.get("n_samples") == info["n_samples"],
            "policy_equal": jsonable(mle.policy) == lg.get("policy"),
            "P_equal": jsonable(mle.P) == lg.get("P"),
            "tv_policy_equal": (truth is not None and lg.get("tv_error_policy")
                                == info["mle"]["error_uniform"]["tv_policy"]),
            "tv_P_equal": (truth is not None and lg.get("tv_error_P")
                           == info["mle"]["error_uniform"]["tv_P"])}
    else:
        info["logged"] = None
    return {"mle": mle, "bayes": bayes}, info


def _error_vs_n(log: RunLog, traj, mdp, masked, adv_cfg, cfg: ReplaySettings,
                missing: list[str]):
    sizes = cfg.sample_sizes if cfg.sample_sizes is not None else tuple(adv_cfg.sample_sizes)
    n_trials = cfg.n_trials if cfg.n_trials is not None else int(adv_cfg.n_trials)
    seed = cfg.seed if cfg.seed is not None else (log.seed if log.seed is not None else 0)
    info: dict[str, Any] = {"sample_sizes": list(sizes), "n_trials": n_trials, "seed": seed,
                            "unvisited": "uniform", "estimator": "mle"}
    if mdp is None or masked is None:
        info["reason"] = "needs the empirical MDP and the masked plan"
        return {}, None, info
    X, U = mdp["P"].shape[1], mdp["P"].shape[0]
    truth = adversary.TrueModel(mdp["P"], masked["policy"])
    observed = None
    if traj is not None:
        n_obs = traj.states.size - 1
        ns = [n for n in sizes if n < n_obs] + [n_obs]
        pol, Pe = [], []
        for n in ns:
            sub = adversary.Trajectory(traj.states[: n + 1], traj.actions[: n + 1])
            e = adversary.estimation_error(adversary.estimate_mle(sub, X, U), truth, "uniform")
            pol.append(e.policy.tv_sum)
            Pe.append(e.P.tv_sum)
        observed = {"n": np.array(ns), "policy": np.array(pol), "P": np.array(Pe)}
        info["observed"] = {"n": ns, "tv_policy": pol, "tv_P": Pe,
                            "note": "one realisation: the first N epochs of the closed loop"}
    curves: dict[str, adversary.ErrorCurve] = {}
    if n_trials > 0:
        rng = np.random.default_rng([seed, REPLAY_STREAM])
        m = control.MDP(mdp["P"], mdp["cost"])
        for comp in ("policy", "P"):
            curves[comp] = adversary.error_curve(m, masked["policy"], sizes, n_runs=n_trials,
                                                 rng=rng, component=comp, unvisited="uniform")
        info["monte_carlo"] = {c: cv.to_dict() for c, cv in curves.items()}
    return curves, observed, info


def _noisy_adversary(epochs, bins_seq, traj, mdp, masked, scn, adv_cfg, cfg: ReplaySettings,
                     log: RunLog, X: int, U: int):
    """The misreading adversary of :mod:`sim.replay.observe` (if sigma > 0 or c > 0)."""
    from sim.analysis.empirical import StateGrid
    from sim.replay.observe import action_confusion_matrix, misread, state_confusion_matrix

    sigma = cfg.sinr_noise_db if cfg.sinr_noise_db is not None else adv_cfg.sinr_noise_db
    c = cfg.action_confusion if cfg.action_confusion is not None else adv_cfg.action_confusion
    info: dict[str, Any] = {"sinr_noise_db": float(sigma), "action_confusion": float(c)}
    if sigma == 0 and c == 0:
        info["reason"] = "the adversary reads states and actions exactly"
        return info, {}
    if scn is None:
        info["reason"] = "needs the state grid of the scenario metadata"
        return info, {}
    grid = StateGrid(scn.control.n_states, scn.control.sinr_min_db, scn.control.sinr_max_db)
    sinr_of = {int(k): float(v) for ph in PHASES
               for k, v in zip(epochs[ph]["epoch"], epochs[ph]["sinr_db"], strict=True)}
    k0 = int(epochs["closed_loop"]["epoch"][0])
    if k0 - 1 not in sinr_of:
        info["reason"] = f"epoch {k0 - 1} (whose SINR is the first closed-loop state) missing"
        return info, {}
    rho = np.append(sinr_of[k0 - 1], epochs["closed_loop"]["sinr_db"])
    if not np.array_equal(grid.bin(rho), bins_seq):
        info["reason"] = "the logged SINRs do not bin to the logged states"
        return info, {}
    seed = cfg.seed if cfg.seed is not None else (log.seed if log.seed is not None else 0)
    rng = np.random.default_rng([seed, REPLAY_STREAM, 1])
    obs = misread(traj.states, traj.actions, rho, grid, mdp["bin_map"], n_actions=U,
                  sigma_db=float(sigma), action_confusion=float(c), rng=rng)
    all_rho = np.concatenate([epochs[ph]["sinr_db"] for ph in PHASES])
    Cs = state_confusion_matrix(all_rho, grid, mdp["bin_map"], float(sigma))
    Ca = action_confusion_matrix(U, float(c))
    conf = adversary.Confusion(states=Cs if sigma > 0 else None,
                               actions=Ca if c > 0 else None)
    naive = adversary.estimate_mle(obs, X, U)
    em = adversary.estimate_em(obs, X, U, conf)
    truth = None
    if masked is not None and masked["policy"].shape == (X, U):
        truth = adversary.TrueModel(mdp["P"], masked["policy"])
    info.update(seed=seed, misread_states=int(np.sum(obs.states != traj.states)),
                misread_actions=int(np.sum(obs.actions != traj.actions)),
                n_observations=int(obs.states.size), state_confusion=Cs,
                action_confusion_matrix=Ca, observed_states=obs.states,
                observed_actions=obs.actions, mle_on_misread=_est_dict(naive, truth, False),
                em=_est_dict(em, truth, False) | {"info": em.info})
    return info, {"mle_misread": naive, "em": em}


#: (name, path in the replay summary, path in the run summary)
_RUN_CHECKS = (
    ("empirical_mdp.counts", ("empirical_mdp", "counts"), ("empirical_mdp", "counts")),
    ("empirical_mdp.P", ("empirical_mdp", "P"), ("empirical_mdp", "P")),
    ("markov_test.statistic", ("markov_test", "recomputed", "statistic"),
     ("markov_test", "statistic")),
    ("adversary_estimate.policy", ("adversary", "mle", "policy"),
     ("adversary_estimate", "policy")),
    ("adversary_estimate.P", ("adversary", "mle", "P"), ("adversary_estimate", "P")),
    ("adversary_estimate.n_samples", ("adversary", "n_samples"),
     ("adversary_estimate", "n_samples")),
    ("realised.adversary_tv_policy", ("adversary", "mle", "error_uniform", "tv_policy"),
     ("realised", "adversary_tv_policy")),
    ("realised.adversary_tv_P", ("adversary", "mle", "error_uniform", "tv_P"),
     ("realised", "adversary_tv_P")),
    ("realised.cost", ("closed_loop", "cost"), ("realised", "cost")),
    ("realised.occupation", ("closed_loop", "occupation"), ("realised", "occupation")),
)


def _get(d: Any, path: tuple[str, ...]) -> Any:
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _check_run_summary(log: RunLog, summary: dict, mdp_info) -> dict[str, Any]:
    rec = log.records("/run/summary")
    if not rec:
        return {"available": False, "reason": "/run/summary was not recovered"}
    run = rec[-1]["summary"]
    mine = jsonable(summary)
    checks = {}
    paths = list(_RUN_CHECKS)
    for kind in ("unmasked", "masked"):
        for name, _, _ in LOGDET_FORMS:
            paths.append((f"plans.{kind}.logdet.{name}", ("plans", kind, "logdet", name),
                          ("plans", kind, "logdet", name)))
    for name, p_mine, p_run in paths:
        a, b = _get(mine, p_mine), _get(run, p_run)
        checks[name] = {"replay": a, "run": b, "equal": a is not None and a == b}
    return {"available": True, "checks": checks,
            "all_equal": all(c["equal"] for c in checks.values())}


__all__ = ["ReplayError", "ReplayResult", "ReplaySettings", "replay_file", "replay_log",
           "write_summary", "logdet_all", "jsonable"]
