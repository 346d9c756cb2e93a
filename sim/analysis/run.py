r"""``mfrsim run``: a scenario through all three timescales, end to end (DESIGN §2, §5, §7).

Pipeline of :func:`run_scenario`:

1. warm-up epochs (actions in turn) populate the track table and give x_0;
2. **exploration** (:meth:`sim.engine.engine.Engine.explore`) collects (x_k, u_k, x_{k+1}, cost_k);
3. the **empirical MDP** (:func:`sim.analysis.empirical.estimate_empirical_mdp`): reachable states,
   Dirichlet-posterior P_ij(u) with credible intervals, c(i,u) = C_rho(rho) C_u, counts;
   the Markov-order test; whether the fine and coarse modes' P differ beyond their
   intervals;
4. the **plans**: unmasked (eq:LPPrim, :func:`control.solve_plan`) and masked (the budgeted
   eq:ECCMLog1 of ``[control.masking]``, exact Fisher form by default), log det F in every
   form, and the masked plan's sensitivity to the Dirichlet prior strength;
5. **predicted** closed-loop behaviour: for posterior draws of (P, c), a Markov chain of the
   closed-loop length under the masked plan gives the predictive law of the realised
   occupation, average cost and the adversary's errors (both the parameter and the
   finite-sample spread); equal-tailed intervals at ``level``;
6. the **closed loop** under the masked plan while the adversary watches (count MLE of the
   plan and of P from the observed (x_k, u_k)), and whether the realised numbers fall
   inside the predicted intervals.

Every epoch, dwell, detection, track table, the MDP (with counts), both plans, the
adversary's estimate and the summary go to ``run.mcap``; ``summary.json`` holds results
only (no times, no paths), so one seed gives one byte-identical file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import adversary
import control
from control import MaskingProblem

from sim.analysis.empirical import EmpiricalMDP, estimate_empirical_mdp, markov_order_test, prior_alpha
from sim.engine.engine import Engine, EpochRecord, resolve_background
from sim.engine.epoch import EpochResult
from sim.log.recorder import Recorder
from sim.log.schemas import SchemaRegistry, TopicSchema, default_registry

SUMMARY_VERSION = 2
#: Fisher forms reported for every plan: (name, form, block)
LOGDET_FORMS = (("exact", "exact", "both"), ("paper", "paper", "both"),
                ("structured_both", "structured", "both"),
                ("structured_mu", "structured", "policy"),
                ("structured_p", "structured", "transition"))
PRIOR_SWEEP = (0.1, 0.5, 1.0, 2.0, 5.0)


# ------------------------------------------------------------------------------ schemas
def _num():
    return {"type": "number"}


def _nnum():
    return {"type": ["number", "null"]}


def _arr(items):
    return {"type": "array", "items": items}


def _obj(props, required=None, extra=False):
    return {"type": "object", "properties": props,
            "required": list(props) if required is None else required,
            "additionalProperties": extra}


_LOGDETS = {"type": "object", "additionalProperties": {"type": ["number", "string"]}}


def engine_registry() -> SchemaRegistry:
    """The default layer topics plus the engine's (new topics v1, extended ones v2)."""
    reg = default_registry().copy()
    reg.register(TopicSchema("/physical/dwells", 1, _obj({
        "epoch": {"type": "integer", "minimum": 0}, "phase": {"type": "string"},
        "mode": {"type": "string"},
        "dwells": _arr(_obj({
            "frame": {"type": "integer", "minimum": 0}, "look_deg": _num(),
            "n_pulses": {"type": "integer", "minimum": 1}, "track_id": {"type": "integer"},
            "targets": _arr({"type": "integer"}), "snr_db": _arr(_num()),
            "sinr_opt_db": _arr(_num()), "sinr_db": _arr(_num()),
            "detected": _arr({"type": "boolean"}),
            "n_false_alarms": {"type": "integer", "minimum": 0},
            "background": {"type": "boolean"}}))}),
        "every CPI of one epoch: look, pulses, illuminated targets and their SINRs"))
    reg.register(TopicSchema("/physical/detections", 2, _obj({
        "epoch": {"type": "integer", "minimum": 0},
        "detections": _arr(_obj({
            "dwell": {"type": "integer", "minimum": 0}, "target": {"type": ["integer", "null"]},
            "range_m": _num(), "azimuth_deg": _num(), "range_rate_mps": _num(),
            "sinr_db": _num(), "background": {"type": "boolean"}}))}),
        "the epoch's detections (global azimuth, ground range); target null = false alarm"),
        replace=True)
    reg.register(TopicSchema("/control/epoch", 2, _obj({
        "epoch": {"type": "integer", "minimum": 0},
        "phase": {"enum": ["warmup", "exploration", "closed_loop"]},
        "t_s": _num(), "state": {"type": "integer", "minimum": -1},
        "action": {"type": "integer", "minimum": 0}, "action_label": {"type": "string"},
        "sinr_db": _num(), "next_state": {"type": "integer", "minimum": 0},
        "resource_cost": _num(), "time_used_s": _num(), "energy_j": _num(),
        "n_detections": {"type": "integer", "minimum": 0},
        "platform_position_m": _arr(_num())},
        required=["epoch", "phase", "t_s", "state", "action", "action_label", "sinr_db",
                  "next_state", "resource_cost", "time_used_s", "energy_j",
                  "n_detections"]),
        "one decision epoch: SINR bin x_k (-1 before the first), u_k, rho_k, C_u,k, x_{k+1}"),
        replace=True)
    reg.register(TopicSchema("/control/mdp", 1, _obj(
        {"epoch": {"type": "integer", "minimum": 0}, "mdp": {"type": "object"},
         "markov_test": {"type": "object"}, "markov_test_previous_action": {"type": "object"}}),
        "the empirical MDP: P, intervals, c, counts (sim.analysis.empirical.EmpiricalMDP.to_dict)"))
    reg.register(TopicSchema("/control/plan", 2, _obj({
        "epoch": {"type": "integer", "minimum": 0}, "kind": {"type": "string"},
        "bins": _arr({"type": "integer"}), "policy": _arr(_arr(_num())),
        "occupation": _arr(_arr(_num())), "average_cost": _num(), "logdet": _LOGDETS,
        "info": {"type": "object"}}),
        "a sensing plan mu(u|i) (X, U), occupation pi, cost and log det F in every form"),
        replace=True)
    reg.register(TopicSchema("/adversary/estimate", 2, _obj({
        "epoch": {"type": "integer", "minimum": 0}, "estimator": {"type": "string"},
        "n_samples": {"type": "integer", "minimum": 0}, "policy": _arr(_arr(_num())),
        "P": _arr(_arr(_arr(_num()))), "tv_error_policy": _num(), "tv_error_P": _num(),
        "unvisited_rows": {"type": "integer", "minimum": 0}}),
        "the adversary's count MLE from the closed-loop (x_k, u_k) and its TV errors"),
        replace=True)
    reg.register(TopicSchema("/run/summary", 1, _obj({"summary": {"type": "object"}}),
                             "the run's summary.json content, for replay comparison"))
    return reg


# ------------------------------------------------------------------------------ helpers
def _finite_or_str(x: float) -> float | str:
    x = float(x)
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def logdet_forms(pi: np.ndarray, P: np.ndarray) -> dict[str, float | str]:
    """log det F of plan ``pi`` (X, U) under P in every form (non-finite as "inf"/"-inf")."""
    out = {}
    for name, form, block in LOGDET_FORMS:
        out[name] = _finite_or_str(control.fisher.logdet(pi, P, form, block, check=False))
    return out


def _tv_rows(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over rows of the total variation between two row-stochastic arrays."""
    return float(np.mean(0.5 * np.abs(np.asarray(a) - np.asarray(b)).sum(axis=-1)))


def action_effect(emp: EmpiricalMDP) -> list[dict]:
    """Do the fine and coarse modes' P differ beyond their credible intervals?

    For each (fine, coarse) pair of the same kind: the states i where some entry j has
    disjoint intervals [P_lower, P_upper] under the two actions.
    """
    labels = list(emp.action_labels)
    out = []
    for kind in ("scan", "track"):
        f, c = f"fine_{kind}", f"coarse_{kind}"
        if f not in labels or c not in labels:
            continue
        uf, uc = labels.index(f), labels.index(c)
        disjoint = (emp.P_lower[uf] > emp.P_upper[uc]) | (emp.P_lower[uc] > emp.P_upper[uf])
        rows = [int(i) for i in np.flatnonzero(disjoint.any(axis=1))]
        out.append({"fine": f, "coarse": c, "states_differing": rows,
                    "n_states": emp.n_states, "differ": bool(rows),
                    "tv_mean": _tv_rows(emp.P[uf], emp.P[uc])})
    return out


def solve_plans(emp: EmpiricalMDP, masking) -> dict[str, Any]:
    """Unmasked LP plan and the budgeted masked plan of the empirical MDP."""
    mdp = emp.mdp()
    p0 = control.solve_plan(mdp)
    out = {"unmasked": {"pi": p0.pi, "policy": p0.policy, "cost": float(p0.cost),
                        "info": {"status": p0.status, "deterministic": bool(p0.deterministic)}}}
    if masking.problem == "none":
        out["masked"] = out["unmasked"]
        return out
    prob = MaskingProblem(mdp, p0.pi, pi_min=masking.pi_min)
    b_max = prob.b_max
    clipped = masking.budget > b_max
    # a budget beyond b_max cannot lower log det F further: the unconstrained minimiser
    m = prob.unconstrained if clipped else prob.solve_budget(masking.budget)
    if not m.converged:
        raise RuntimeError(f"masking did not converge (status {m.status!r}, KKT residual "
                           f"{m.kkt_residual:.3g})")
    out["masked"] = {"pi": m.pi, "policy": m.policy, "cost": float(m.cost),
                     "info": {"status": m.status, "budget": masking.budget,
                              "b_max": float(b_max), "budget_clipped_to_b_max": bool(clipped),
                              "budget_active": bool(m.budget_active),
                              "multiplier": _finite_or_str(m.multiplier),
                              "kkt_residual": float(m.kkt_residual), "form": m.form,
                              "cost_perturbation": float(m.cost_perturbation),
                              "floor_binds": bool(m.floor_binds)}}
    return out


def prior_sensitivity(emp: EmpiricalMDP, masking, masked_policy: np.ndarray) -> list[dict]:
    """The masked plan for other Dirichlet concentrations alpha (same counts)."""
    out = []
    X = emp.n_states
    for a in PRIOR_SWEEP:
        P = (emp.counts + a) / (emp.counts.sum(axis=2, keepdims=True) + X * a)
        e2 = _with_P(emp, P)
        plans = solve_plans(e2, masking)
        out.append({"alpha": a, "masked_policy_tv_vs_default": _tv_rows(
            plans["masked"]["policy"], masked_policy),
            "masked_cost": plans["masked"]["cost"], "unmasked_cost": plans["unmasked"]["cost"],
            "masked_logdet_exact": logdet_forms(plans["masked"]["pi"], P)["exact"]})
    return out


def _with_P(emp: EmpiricalMDP, P: np.ndarray) -> EmpiricalMDP:
    return dataclasses.replace(emp, P=P)


@dataclass(frozen=True)
class ClosedLoopStats:
    """Occupation (X, U), average cost, adversary TV errors (policy, P) of one trajectory."""

    occupation: np.ndarray
    cost: float
    tv_policy: float
    tv_P: float


def trajectory_stats(states: np.ndarray, actions: np.ndarray, costs: np.ndarray,
                     emp: EmpiricalMDP, policy: np.ndarray) -> tuple[ClosedLoopStats, Any]:
    """Statistics of a closed-loop trajectory (states, actions (n+1,), costs (n,))."""
    X, U = emp.n_states, emp.n_actions
    occ = np.zeros((X, U))
    np.add.at(occ, (states[:-1], actions[:-1]), 1.0)
    occ /= max(states.size - 1, 1)
    est = adversary.estimate_mle(adversary.Trajectory(states, actions), X, U)
    err = adversary.estimation_error(est, adversary.TrueModel(emp.P, policy), "uniform")
    return ClosedLoopStats(occ, float(np.mean(costs)), err.policy.tv_sum, err.P.tv_sum), est


def predict_closed_loop(emp: EmpiricalMDP, policy: np.ndarray, n: int,
                        rng: np.random.Generator, *, n_draws: int = 1000,
                        level: float = 0.99) -> dict[str, Any]:
    """Predictive intervals of the closed-loop statistics (module doc, step 5); a fitted
    Dirichlet alpha is drawn too (:meth:`EmpiricalMDP.draw_alpha`). The per-draw values are
    returned under ``"draws"`` (popped by the caller before JSON)."""
    Ps = emp.draw_P(rng, n_draws, emp.draw_alpha(rng, n_draws))
    X, U = emp.n_states, emp.n_actions
    occ, cost, tvp, tvP = [], [], [], []
    for d in range(n_draws):
        mdp = control.MDP(Ps[d], emp.cost)
        traj = adversary.sample_trajectory(mdp, policy, n, rng)
        s, a = traj.states, traj.actions
        c_mean = emp.cost + emp.cost_se * rng.standard_normal((X, U))
        costs = np.empty(n)
        pair = s[:n] * U + a[:n]
        for p in np.unique(pair):   # bootstrap the per-epoch spread of each pair
            idx = np.flatnonzero(pair == p)
            smp = emp.cost_samples[p]
            i, u = divmod(int(p), U)
            costs[idx] = smp[rng.integers(smp.size, size=idx.size)] - emp.cost[i, u] \
                + c_mean[i, u]
        st, _ = trajectory_stats(s, a, costs, emp, policy)
        occ.append(st.occupation)
        cost.append(st.cost)
        tvp.append(st.tv_policy)
        tvP.append(st.tv_P)
    occ = np.array(occ)
    mean_occ = occ.mean(axis=0)
    tail = (1 - level) / 2
    q = lambda v: [float(np.quantile(v, tail)), float(np.quantile(v, 1 - tail))]  # noqa: E731
    occ_dist = 0.5 * np.abs(occ - mean_occ).sum(axis=(1, 2))
    return {"n_draws": n_draws, "level": level, "n_epochs": n,
            "occupation_mean": mean_occ, "occupation_lower": np.quantile(occ, tail, axis=0),
            "occupation_upper": np.quantile(occ, 1 - tail, axis=0),
            "occupation_tv_interval": q(occ_dist), "cost_mean": float(np.mean(cost)),
            "cost_interval": q(cost), "tv_policy_mean": float(np.mean(tvp)),
            "tv_policy_interval": q(tvp), "tv_P_mean": float(np.mean(tvP)),
            "tv_P_interval": q(tvP),
            "draws": {"cost": np.array(cost), "occupation_tv": occ_dist,
                      "adversary_tv_policy": np.array(tvp), "adversary_tv_P": np.array(tvP)}}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return x


# ------------------------------------------------------------------------------ logging
class _EpochLogger:
    """Turns engine epochs into MCAP messages (or nothing when ``rec`` is None)."""

    def __init__(self, rec: Recorder | None, labels: tuple[str, ...]) -> None:
        self.rec, self.labels = rec, labels
        self.seconds = 0.0

    def __call__(self, phase: str, k: int, state_bin: int, action: int,
                 res: EpochResult) -> None:
        if self.rec is None:
            return
        t0 = time.perf_counter()
        rec, t = self.rec, res.t_s
        rec.write("/physical/dwells", {"epoch": k, "phase": phase, "mode": self.labels[action],
                                       "dwells": [{
                                           "frame": d.frame,
                                           "look_deg": math.degrees(d.look_rad),
                                           "n_pulses": d.n_pulses, "track_id": d.track_id,
                                           "targets": list(d.target_ids),
                                           "snr_db": list(d.snr_db),
                                           "sinr_opt_db": list(d.sinr_opt_db),
                                           "sinr_db": list(d.sinr_db),
                                           "detected": list(d.detected),
                                           "n_false_alarms": d.n_false_alarms,
                                           "background": d.background}
                                           for d in res.dwells]}, time_s=t)
        rec.write("/physical/detections", {"epoch": k, "detections": [{
            "dwell": d.dwell, "target": None if d.target_id < 0 else d.target_id,
            "range_m": d.range_m, "azimuth_deg": math.degrees(d.azimuth_rad),
            "range_rate_mps": d.range_rate_mps, "sinr_db": d.sinr_db,
            "background": d.background} for d in res.detections]}, time_s=t)
        rec.write("/tracking/tracks", {"epoch": k, "tracks": [{
            "id": tr.track_id, "status": tr.status, "state": tr.x.tolist(),
            "covariance_diag": np.diag(tr.P).tolist(), "class": tr.most_likely_class,
            "nis": tr.nis} for tr in res.tracks]}, time_s=t)
        self.seconds += time.perf_counter() - t0

    def epoch(self, r: EpochRecord, res_t: float, n_det: int, res: EpochResult) -> None:
        if self.rec is None:
            return
        t0 = time.perf_counter()
        self.rec.write("/control/epoch", {
            "epoch": r.k, "phase": r.phase, "t_s": res_t, "state": r.state_bin,
            "action": r.action, "action_label": self.labels[r.action], "sinr_db": r.sinr_db,
            "next_state": r.next_bin, "resource_cost": r.resource_cost,
            "time_used_s": res.time_used_s, "energy_j": res.energy_j,
            "n_detections": n_det,
            "platform_position_m": [float(v) for v in res.platform_position_m]},
            time_s=res_t)
        self.seconds += time.perf_counter() - t0


@dataclass
class RunTimings:
    """Wall-clock seconds per layer (console / benchmark only; never in the summary)."""

    total_s: float = 0.0
    epochs_s: float = 0.0
    control_s: float = 0.0
    prediction_s: float = 0.0
    logging_s: float = 0.0
    tracking_s: float = 0.0
    n_epochs: int = 0
    extra: dict = field(default_factory=dict)


def run_scenario(scenario, out_dir: str | Path | None, *, log: bool | None = None,
                 plots: bool | None = None, validate: bool = False,
                 progress: Callable[[str, int], Callable[[], None]] | None = None,
                 scenario_toml: str | None = None, fidelity: str | None = None,
                 n_draws: int = 1000, level: float = 0.99, min_pair_visits: int = 50,
                 background: str | None = "auto",
                 epoch_options: dict[str, str] | None = None) -> tuple[dict[str, Any], RunTimings]:
    """Run the whole pipeline (module doc); returns (summary, timings).

    out_dir : where run.mcap, summary.json and the plots go (None: write nothing).
    log, plots : override ``run.log`` / ``run.plots``. validate : check every message
    against its schema while writing. progress(phase, n) -> tick callable (progress bars).
    background : a scan action run as a background search raster in every epoch
        (:class:`sim.engine.epoch.EpochConfig`), None for none (needs ``run.track_maintenance =
        "action"``), or "auto": the scenario's ``run.background_search`` (the default;
        docs/engine.md says why). The logged scenario records what ran.
    epoch_options : extra :class:`sim.engine.epoch.EpochConfig` settings (``state_task``,
        ``track_maintenance``; docs/engine.md reports what they change), None for none.
    """
    background = resolve_background(scenario, background)
    # the scenario as run (an explicit background / epoch_options override its [run] keys),
    # so that the logged scenario replays as what ran
    opts = dict(epoch_options or {})
    as_run = dataclasses.replace(
        scenario.run, background_search="none" if background is None else background,
        track_maintenance=opts.get("track_maintenance", scenario.run.track_maintenance),
        state_task=opts.get("state_task", scenario.run.state_task))
    if as_run != scenario.run:
        scenario = scenario.replace(run=as_run)
    t_start = time.perf_counter()
    tm = RunTimings()
    rc = scenario.run
    log = rc.log if log is None else log
    plots = rc.plots if plots is None else plots
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    recorder = None
    if scenario_toml is None:
        from sim.scenario.io import scenario_to_toml
        scenario_toml = scenario_to_toml(scenario)
    if out is not None and log:
        recorder = Recorder(out / "run.mcap", registry=engine_registry(),
                            scenario_toml=scenario_toml, seed=scenario.seed,
                            chunk_size_bytes=rc.log_chunk_size_bytes,
                            compression=rc.log_compression, validate=validate,
                            flush_interval_s=None,
                            flush_every_messages=4 * rc.log_flush_every_epochs,
                            metadata={"run_settings": {
                                "min_pair_visits": str(min_pair_visits),
                                "n_draws": str(n_draws), "level": repr(float(level)),
                                "background": str(background),
                                "fidelity": str(fidelity if fidelity is not None
                                                else rc.fidelity)}})
    try:
        if recorder is not None:
            recorder.open()
        summary = _pipeline(scenario, recorder, tm, progress, fidelity, n_draws, level,
                            min_pair_visits, background, epoch_options)
        t_end = summary.pop("_t_end_s")
        if recorder is not None:
            recorder.write("/run/summary", {"summary": summary}, time_s=t_end)
    except BaseException as exc:
        if recorder is not None:
            status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "error"
            recorder.close(status, f"{type(exc).__name__}: {exc}")
        raise
    if recorder is not None:
        recorder.close("complete")
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
        if plots:
            from sim.analysis.plots import plot_run
            plot_run(summary, out)
    tm.total_s = time.perf_counter() - t_start
    return summary, tm


def _pipeline(scn, recorder, tm: RunTimings, progress, fidelity, n_draws, level,
              min_pair_visits, background, epoch_options=None) -> dict:
    eng = Engine(scn, fidelity=fidelity, background=background, epoch_options=epoch_options)
    track_step = eng.tracker.step

    def timed_track_step(*a, **kw):
        t0 = time.perf_counter()
        try:
            return track_step(*a, **kw)
        finally:
            tm.tracking_s += time.perf_counter() - t0

    eng.tracker.step = timed_track_step
    lg = _EpochLogger(recorder, eng.action_labels)
    eng.on_epoch = lg
    U = eng.n_actions
    records: dict[str, list] = {"warmup": [], "exploration": [], "closed_loop": []}
    last: dict[str, Any] = {}

    def on_epoch(phase, k, sb, a, res):
        lg(phase, k, sb, a, res)
        last["res"] = res

    eng.on_epoch = on_epoch

    def run_phase(name: str, fn, n: int):
        tick = progress(name, n) if progress is not None else None
        t0 = time.perf_counter()
        recs = fn(tick)
        tm.epochs_s += time.perf_counter() - t0
        return recs

    # epoch records also go to /control/epoch: wrap Engine.step
    orig_step = eng.step

    def step(action, phase):
        r = orig_step(action, phase)
        res = last["res"]
        lg.epoch(r, res.t_s, len(res.detections), res)
        records[phase].append((r, res.t_s))
        return r

    eng.step = step
    n_warm = 2 * U
    run_phase("warm-up", lambda tick: eng.warm_up(n_warm), n_warm)
    run_phase("exploration", lambda tick: eng.explore(
        scn.run.exploration_epochs, rule=scn.run.exploration, progress=tick),
        scn.run.exploration_epochs)
    t0 = time.perf_counter()
    ex = [r for r, _ in records["exploration"]]
    c = scn.control
    bins_seq = np.array([r.state_bin for r in ex] + [ex[-1].next_bin])
    acts = np.array([r.action for r in ex] + [0])
    emp = estimate_empirical_mdp(
        bins_seq, acts, np.array([r.sinr_db for r in ex]),
        np.array([r.resource_cost for r in ex]), n_bins=eng.grid.n_bins,
        action_labels=eng.action_labels, alpha=prior_alpha(c), level=level,
        fallback_alpha=c.dirichlet_prior, chi=c.chi_db, min_pair_visits=min_pair_visits)
    states_ex = emp.bin_map[bins_seq]
    mtest = markov_order_test(states_ex, acts, emp.n_states, U)
    prev_u = np.concatenate([[0], acts[:-1]])              # h_k = u_{k-1}
    mtest_u = markov_order_test(states_ex, acts, emp.n_states, U, previous=prev_u,
                                n_previous=U)
    plans = solve_plans(emp, c.masking)
    sens = prior_sensitivity(emp, c.masking, plans["masked"]["policy"])
    tm.control_s += time.perf_counter() - t0
    k_now = eng.k
    t_now = float(records["exploration"][-1][1])
    if recorder is not None:
        recorder.write("/control/mdp", {"epoch": k_now, "mdp": _jsonable(emp.to_dict()),
                                        "markov_test": mtest.to_dict(),
                                        "markov_test_previous_action": mtest_u.to_dict()},
                        time_s=t_now)
        for kind in ("unmasked", "masked"):
            p = plans[kind]
            recorder.write("/control/plan", {
                "epoch": k_now, "kind": kind, "bins": emp.bins.tolist(),
                "policy": p["policy"].tolist(), "occupation": p["pi"].tolist(),
                "average_cost": p["cost"], "logdet": logdet_forms(p["pi"], emp.P),
                "info": _jsonable(p["info"])}, time_s=t_now)
    t0 = time.perf_counter()
    n_cl = scn.run.closed_loop_epochs
    pred = predict_closed_loop(emp, plans["masked"]["policy"], n_cl, eng.rng["adversary"],
                               n_draws=n_draws, level=level)
    tm.prediction_s += time.perf_counter() - t0
    run_phase("closed loop", lambda tick: eng.closed_loop(
        plans["masked"]["policy"], emp.bin_map, n_cl, progress=tick), n_cl)
    cl = [r for r, _ in records["closed_loop"]]
    s_cl = emp.bin_map[np.array([r.state_bin for r in cl] + [cl[-1].next_bin])]
    a_cl = np.array([r.action for r in cl] + [cl[-1].action])
    from sim.analysis.empirical import c_rho
    cost_cl = c_rho(np.array([r.sinr_db for r in cl]), c.chi_db) * np.array(
        [r.resource_cost for r in cl])
    t0 = time.perf_counter()
    real, est = trajectory_stats(s_cl, a_cl, cost_cl, emp, plans["masked"]["policy"])
    tm.control_s += time.perf_counter() - t0
    t_end = float(records["closed_loop"][-1][1])
    if recorder is not None:
        recorder.write("/adversary/estimate", {
            "epoch": eng.k - 1, "estimator": "mle", "n_samples": int(s_cl.size - 1),
            "policy": est.policy.tolist(), "P": est.P.tolist(),
            "tv_error_policy": real.tv_policy, "tv_error_P": real.tv_P,
            "unvisited_rows": int(np.sum(est.A_row_counts == 0))}, time_s=t_end)
    occ_tv = 0.5 * float(np.abs(real.occupation - pred["occupation_mean"]).sum())
    draws = pred.pop("draws")
    realised_vals = {"cost": real.cost, "occupation_tv": occ_tv,
                     "adversary_tv_policy": real.tv_policy, "adversary_tv_P": real.tv_P}
    # where the realised value falls in its predictive law (fraction of draws below it)
    quantile = {k: float(np.mean(draws[k] < v)) for k, v in realised_vals.items()}
    inside = {
        "cost": pred["cost_interval"][0] <= real.cost <= pred["cost_interval"][1],
        "adversary_tv_policy": pred["tv_policy_interval"][0] <= real.tv_policy
        <= pred["tv_policy_interval"][1],
        "adversary_tv_P": pred["tv_P_interval"][0] <= real.tv_P <= pred["tv_P_interval"][1],
        "occupation_tv": occ_tv <= pred["occupation_tv_interval"][1],
        "occupation_entries_inside": float(np.mean(
            (real.occupation >= pred["occupation_lower"] - 1e-12)
            & (real.occupation <= pred["occupation_upper"] + 1e-12))),
    }
    tm.logging_s = lg.seconds
    tm.n_epochs = eng.k
    tm.extra = {"cache_hits": eng.physics.cache_hits, "cache_misses": eng.physics.cache_misses}
    sinr_series = {ph: [float(r.sinr_db) for r, _ in records[ph]] for ph in records}
    action_series = {ph: [int(r.action) for r, _ in records[ph]] for ph in records}
    summary = {
        "summary_version": SUMMARY_VERSION,
        "scenario": scn.name, "seed": scn.seed,
        "fidelity": eng.epoch_config.fidelity,
        "background_search": background,
        "epoch": {"state_task": eng.epoch_config.state_task,
                  "track_maintenance": eng.epoch_config.track_maintenance},
        "n_epochs": {ph: len(records[ph]) for ph in records},
        "state_grid": {"n_bins": eng.grid.n_bins, "lo_db": eng.grid.lo_db,
                       "hi_db": eng.grid.hi_db},
        "action_labels": list(eng.action_labels),
        "empirical_mdp": emp.to_dict(),
        "min_pair_count": int(emp.pair_counts.min()),
        "min_pair_visits": min_pair_visits,
        "markov_test": mtest.to_dict(),
        "markov_test_previous_action": mtest_u.to_dict(),
        "action_effect": action_effect(emp),
        "plans": {k: {"policy": v["policy"], "occupation": v["pi"], "cost": v["cost"],
                      "logdet": logdet_forms(v["pi"], emp.P), "info": v["info"]}
                  for k, v in plans.items()},
        "prior_sensitivity": sens,
        "predicted": pred,
        "realised": {"occupation": real.occupation, "cost": real.cost,
                     "adversary_tv_policy": real.tv_policy, "adversary_tv_P": real.tv_P,
                     "occupation_tv_to_predicted_mean": occ_tv,
                     "predictive_quantile": quantile},
        "inside_predicted": inside,
        "adversary_estimate": {"policy": est.policy, "P": est.P,
                               "n_samples": int(s_cl.size - 1)},
        "series": {"sinr_db": sinr_series, "action": action_series},
        "_t_end_s": t_end,
    }
    return _jsonable(summary)


# ------------------------------------------------------------------------------ results API
@dataclass
class RunResults:
    """A finished run for notebook analysis: ``summary`` (dict) and ``log`` (RunLog).

    Arrays: :attr:`P` (U, X, X), :attr:`counts`, :attr:`cost` (X, U), :meth:`policy`.
    """

    path: Path
    summary: dict

    @property
    def log(self):
        """The MCAP log, decoded (:func:`sim.load_log`)."""
        from sim.log.reader import load_log
        return load_log(self.path / "run.mcap")

    @property
    def P(self) -> np.ndarray:
        return np.array(self.summary["empirical_mdp"]["P"])

    @property
    def counts(self) -> np.ndarray:
        return np.array(self.summary["empirical_mdp"]["counts"])

    @property
    def cost(self) -> np.ndarray:
        return np.array(self.summary["empirical_mdp"]["cost"])

    def policy(self, kind: str = "masked") -> np.ndarray:
        return np.array(self.summary["plans"][kind]["policy"])

    def sinr_series(self, phase: str = "exploration") -> np.ndarray:
        return np.array(self.summary["series"]["sinr_db"][phase])


def load_run(path: str | Path) -> RunResults:
    """Load ``DIR/summary.json`` of a run (the log is read lazily from ``DIR/run.mcap``)."""
    p = Path(path)
    f = p / "summary.json"
    if not f.is_file():
        raise FileNotFoundError(f"load_run: {f} does not exist (not a run directory?)")
    summary = json.loads(f.read_text())
    if summary.get("summary_version") != SUMMARY_VERSION:
        raise ValueError(f"load_run: {f} has summary_version "
                         f"{summary.get('summary_version')!r}, expected {SUMMARY_VERSION}")
    return RunResults(p, summary)
