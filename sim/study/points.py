r"""Point functions of a study: one resolved scenario and seed -> a dict of results.

Every point function runs the same analysis on the empirical MDP it builds
(:func:`analyse_empirical`):

1. empirical MDP: P_hat = Dirichlet posterior mean (counts + alpha) / (n + X alpha) of the
   exploration counts, c_hat the measured costs;
2. the LP sensing plan pi0 (eq:LPPrim, :func:`control.solve_plan`) and the masked plan
   (minimum log det F of form ``masking_form`` within a cost budget (1 + b) c.pi0, the
   control layer's masking solver);
3. log det F of the masked plan in every form (control.fisher; on P_hat, the radar's model);
4. the adversary: a trajectory of ``adversary_epochs`` transitions sampled from (P_hat, masked
   plan), its count MLE, and total-variation errors of the policy, P and A (unvisited rows
   scored as uniform, adversary.estimation_error);
5. the paper's parametric model fitted to the counts and costs (control.fit_paper_model);
6. robustness: ``posterior_draws`` draws P^(d) ~ Dirichlet(counts + alpha); the masked
   *policy* mu is kept and its stationary occupation under P^(d) gives the cost
   c_hat . pi^(d) and log det F^(d) (form ``masking_form``) the plan would really have if the
   physics were P^(d): their spread across draws is the plan's sensitivity to the
   estimation error of P.

Randomness: the point's seed is split with SeedSequence(seed).spawn(3) into the
exploration, adversary and posterior streams.

Point functions (registry :data:`POINT_FUNCTIONS`):

* ``"paper-model"``: the world is the paper's model (eq:Cost, eq:TransProb) with the
  scenario's ``[control.paper]`` settings; exploration samples ``exploration_visits``
  transitions from every (i, u) and the costs are the model's c0 (no cost noise). Cheap:
  a study over chi, K_i, t_u or the exploration budget on the paper's own model.
* ``"engine"``: the physical simulation (sim.engine.engine) explores the scenario and delivers the
  counts and measured costs (see :func:`engine_point`).
"""

from __future__ import annotations

import copy
import json
import warnings
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

import control
from control import fisher

#: log det forms reported (name -> (form, block) of control.fisher.logdet)
LOGDET_FORMS: dict[str, tuple[str, str]] = {
    "exact": ("exact", "both"),
    "paper": ("paper", "both"),
    "policy": ("structured", "policy"),
    "transition": ("structured", "transition"),
    "both": ("structured", "both"),
}

COMMON_QUANTITIES: tuple[str, ...] = (
    "plan_cost",
    "masked_cost",
    "masked_cost_ratio",
    "masking_converged",
    *(f"logdet_{k}" for k in LOGDET_FORMS),
    "adversary_tv_policy",
    "adversary_tv_P",
    "adversary_tv_A",
    "fit_tv_mean",
    "fit_tv_max",
    "fit_deviance_per_df",
    "fit_p_value",
    "fit_chi_db",
    "fit_cost_r2",
    "fit_K_max",
    "robust_cost_std",
    "robust_cost_rel_spread",
    "robust_logdet_std",
    "robust_logdet_q05",
    "robust_logdet_q95",
    "min_visits",
)

ANALYSIS_DEFAULTS: dict[str, Any] = {
    "prior_alpha": 0.5,
    "masking_budget": 0.2,
    "masking_form": "exact",
    "adversary_epochs": 2000,
    "posterior_draws": 32,
}

_ANALYSIS_RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "prior_alpha": (lambda v: v > 0, "> 0"),
    "masking_budget": (lambda v: v >= 0, ">= 0"),
    "masking_form": (lambda v: v in ("exact", "paper", "policy"), "'exact', 'paper' or 'policy'"),
    "adversary_epochs": (lambda v: v >= 1, ">= 1"),
    "posterior_draws": (lambda v: v >= 2, ">= 2"),
    "exploration_visits": (lambda v: v >= 1, ">= 1"),
    "min_pair_visits": (lambda v: v >= 1, ">= 1"),
    "warmup_epochs": (lambda v: v >= 0, ">= 0"),
}


@dataclass(frozen=True)
class PointFunction:
    """A point function: ``run(resolved scenario, seed, analysis) -> dict``.

    quantities : the scalar names it reports; defaults : its [analysis] settings;
    resolve : scenario tables -> resolved, validated, JSON-able tables (raises ValueError).
    """

    name: str
    quantities: tuple[str, ...]
    defaults: Mapping[str, Any]
    resolve: Callable[[dict], dict]
    run: Callable[[dict, int, dict], dict]

    def check_analysis(self, analysis: Mapping[str, Any], *, where: str) -> None:
        """Unknown keys, wrong types and out-of-range values raise ValueError."""
        from sim.study.spec import StudyFileError

        for k, v in analysis.items():
            if k not in self.defaults:
                raise StudyFileError(
                    f"{where}.{k}: unknown setting; point {self.name!r} has {sorted(self.defaults)}"
                )
            d = self.defaults[k]
            ok_type = (
                isinstance(v, str)
                if isinstance(d, str)
                else isinstance(v, int | float) and not isinstance(v, bool)
            )
            if isinstance(d, int) and not isinstance(d, bool) and not isinstance(v, int):
                ok_type = False
            if not ok_type:
                raise StudyFileError(f"{where}.{k}: expected {type(d).__name__}, got {v!r}")
            rule, text = _ANALYSIS_RULES[k]
            if not rule(v):
                raise StudyFileError(f"{where}.{k}: must be {text}, got {v!r}")

    def settings(self, analysis: Mapping[str, Any]) -> dict[str, Any]:
        return {**self.defaults, **analysis}


# ----------------------------------------------------------------------------- analysis


def _f(x: Any) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _stationary_occupation(P: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """pi(i,u) = p(i) mu(u|i) with p the stationary law of P_mu[i,j] = sum_u mu(u|i) P_ij(u)."""
    P_mu = np.einsum("iu,uij->ij", mu, P)
    p = fisher.stationary_distribution(P_mu)
    return p[:, None] * mu


def _logdets(pi: np.ndarray, P: np.ndarray) -> dict[str, float | None]:
    out = {}
    for name, (form, block) in LOGDET_FORMS.items():
        out[f"logdet_{name}"] = _f(
            fisher.logdet(np.clip(pi, 0.0, None), P, form, block, check=False)
        )
    return out


def masked_plan(mdp: control.MDP, pi0: np.ndarray, *, budget: float, form: str) -> dict:
    """The masked plan: min log det F(form) s.t. c . pi <= (1 + budget) c . pi0 (DESIGN §5),
    by the control layer's budget-masking solver (control.mask_budget).

    Returns {"pi": (X, U), "status", "converged", "kkt_residual", "budget_active", "b_max",
    "budget_clipped_to_b_max"}.
    """
    fisher_form, block = LOGDET_FORMS[form]
    prob = control.MaskingProblem(mdp, pi0, form=fisher_form, block=block)
    # A budget beyond b_max cannot lower log det F further (as in `mfrsim run`): a sweep
    # point whose b_max is smaller gets the unconstrained minimiser, flagged as clipped.
    clipped = budget > prob.b_max
    res = prob.unconstrained if clipped else prob.solve_budget(budget)
    return {
        "pi": np.asarray(res.pi, dtype=float),
        "status": str(res.status),
        "converged": bool(res.converged),
        "kkt_residual": float(res.kkt_residual),
        "budget_active": bool(res.budget_active),
        "b_max": float(prob.b_max),
        "budget_clipped_to_b_max": bool(clipped),
    }


def analyse_empirical(
    counts: np.ndarray,
    c_hat: np.ndarray,
    sinr_db: np.ndarray,
    settings: Mapping[str, Any],
    *,
    rng_adversary: np.random.Generator,
    rng_posterior: np.random.Generator,
    truth: control.MDP | None = None,
) -> dict:
    """Steps 1-6 of the module doc. counts (U, X, X), c_hat (X, U), sinr_db (X,) dB.

    truth : the true MDP when it is known (paper-model point): the masked *policy* is then
    also evaluated on it (quantities ``true_*``: its cost relative to the true optimum, its
    exact log det F, and the gap to the log det the radar computed on P_hat).

    Returns {"quantities": {name: float | None}, "details": {...}} (JSON-ready).
    """
    import adversary

    counts = np.asarray(counts, dtype=float)
    alpha = float(settings["prior_alpha"])
    n_actions, n_states, _ = counts.shape
    post = counts + alpha
    P_hat = post / post.sum(axis=-1, keepdims=True)
    mdp = control.MDP(P_hat, c_hat)
    plan = control.solve_plan(mdp)
    pi0 = np.asarray(plan.pi)
    budget = float(settings["masking_budget"])
    form = str(settings["masking_form"])
    masked = masked_plan(mdp, pi0, budget=budget, form=form)
    pi = np.clip(masked["pi"], 0.0, None)
    pi /= pi.sum()
    mu = fisher.policy_from_occupation(pi)
    q: dict[str, float | None] = {
        "plan_cost": _f(plan.cost),
        "masked_cost": _f(np.sum(c_hat * pi)),
        "masked_cost_ratio": _f(np.sum(c_hat * pi) / plan.cost),
        "masking_converged": float(masked["converged"]),
    }
    q.update(_logdets(pi, P_hat))

    traj = adversary.sample_trajectory(mdp, mu, int(settings["adversary_epochs"]), rng_adversary)
    est = adversary.estimate_mle(traj, n_states, n_actions)
    err = adversary.estimation_error(est, adversary.TrueModel(P_hat, mu), "uniform")
    q["adversary_tv_policy"] = _f(err.policy.tv_mean)
    q["adversary_tv_P"] = _f(err.P.tv_mean)
    q["adversary_tv_A"] = _f(err.A.tv_mean)

    try:
        fit = control.fit_paper_model(counts, c_hat, sinr_db)
    except ValueError as exc:  # e.g. one reachable state: eq:TransProb is then unidentifiable
        fit, fs = None, {"error": str(exc)}
    if fit is not None:
        fs = fit.summary()
        q["fit_tv_mean"] = fs["tv_mean"]
        q["fit_tv_max"] = fs["tv_max"]
        q["fit_deviance_per_df"] = _f(fit.transitions.deviance / max(fit.transitions.df, 1))
        q["fit_p_value"] = fs["p_value"]
        q["fit_chi_db"] = _f(fit.costs.chi_db)
        q["fit_cost_r2"] = fs["cost_r2"]
        q["fit_K_max"] = _f(np.nanmax(fit.transitions.K))
    else:
        for k in ("tv_mean", "tv_max", "deviance_per_df", "p_value", "chi_db", "cost_r2", "K_max"):
            q[f"fit_{k}"] = None

    D = int(settings["posterior_draws"])
    draws = rng_posterior.gamma(post[None, ...].repeat(D, axis=0))
    draws /= draws.sum(axis=-1, keepdims=True)
    draws = np.maximum(draws, 1e-300)
    f_form, f_block = LOGDET_FORMS[form]
    costs, logdets = np.empty(D), np.empty(D)
    for d in range(D):
        pi_d = _stationary_occupation(draws[d], mu)
        costs[d] = np.sum(c_hat * pi_d)
        logdets[d] = fisher.logdet(pi_d, draws[d], f_form, f_block, check=False)
    q["robust_cost_std"] = _f(costs.std(ddof=1))
    q["robust_cost_rel_spread"] = _f(
        (np.quantile(costs, 0.95) - np.quantile(costs, 0.05)) / costs.mean()
    )
    finite = logdets[np.isfinite(logdets)]
    q["robust_logdet_std"] = _f(finite.std(ddof=1)) if finite.size > 1 else None
    q["robust_logdet_q05"] = _f(np.quantile(finite, 0.05)) if finite.size else None
    q["robust_logdet_q95"] = _f(np.quantile(finite, 0.95)) if finite.size else None
    q["min_visits"] = _f(counts.sum(axis=-1).min())
    if truth is not None:
        pi_true = _stationary_occupation(np.asarray(truth.P), mu)
        opt_true = control.solve_plan(truth).cost
        q["true_masked_cost_ratio"] = _f(np.sum(truth.c * pi_true) / opt_true)
        q["true_plan_cost_ratio"] = _f(
            np.sum(truth.c * _stationary_occupation(np.asarray(truth.P), plan.policy)) / opt_true
        )
        f_form, f_block = LOGDET_FORMS[form]
        ld_true = fisher.logdet(pi_true, truth.P, f_form, f_block, check=False)
        q["true_logdet"] = _f(ld_true)
        q["logdet_bias"] = (
            _f(q[f"logdet_{form}"] - ld_true) if q[f"logdet_{form}"] is not None else None
        )
    details = {
        "sinr_db": [float(s) for s in sinr_db],
        "visits": counts.sum(axis=-1).T.astype(int).tolist(),
        "counts": counts.astype(int).tolist(),  # (U, X, X) behind every estimate
        "plan_pi": np.round(pi0, 12).tolist(),
        "masked_pi": np.round(pi, 12).tolist(),
        "masking": {k: v for k, v in masked.items() if k != "pi"},
        "fit": fs,
    }
    return {"quantities": q, "details": details}


# ----------------------------------------------------------------------------- paper model


def _resolve_paper(scenario: dict) -> dict:
    from sim.scenario.io import scenario_from_dict

    # Every key is checked, so a typo in a swept or overridden key is an error, not a no-op.
    scn = scenario_from_dict(scenario, source="study point")
    if scn.control.model != "paper":
        raise ValueError(
            f"control.model = {scn.control.model!r}: the paper-model point needs 'paper' "
            "(use point = 'engine' for the physics)"
        )
    scen = copy.deepcopy(scenario)
    table = scen.get("control", {}).get("paper", {})
    if not isinstance(table, dict):
        raise ValueError("[control.paper] must be a table")
    known = set(control.PaperModelConfig.field_names())
    bad = sorted(set(table) - known)
    if bad:
        raise ValueError(f"unknown key control.paper.{bad[0]}; known: {sorted(known)}")
    cfg = control.PaperModelConfig(**table)
    scen.setdefault("control", {})["paper"] = {
        k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()
    }
    return scen


def paper_point(scenario: dict, seed: int, analysis: dict) -> dict:
    """The paper-model point (module doc)."""
    settings = PAPER_POINT.settings(analysis)
    cfg = control.PaperModelConfig(**scenario["control"]["paper"])
    mdp = control.paper_model(cfg)
    rng_explore, rng_adv, rng_post = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)
    )
    n = int(settings["exploration_visits"])
    counts = rng_explore.multinomial(n, mdp.P).astype(float)  # (U, X, X), n per row
    return analyse_empirical(
        counts,
        np.asarray(mdp.c),
        cfg.bin_sinr_db(),
        settings,
        rng_adversary=rng_adv,
        rng_posterior=rng_post,
        truth=mdp,
    )


PAPER_POINT = PointFunction(
    name="paper-model",
    quantities=(
        *COMMON_QUANTITIES,
        "true_masked_cost_ratio",
        "true_plan_cost_ratio",
        "true_logdet",
        "logdet_bias",
    ),
    defaults={**ANALYSIS_DEFAULTS, "exploration_visits": 200},
    resolve=_resolve_paper,
    run=paper_point,
)

# ----------------------------------------------------------------------------- engine

#: scenario control.fisher_form -> the analysis' masking form (forms that masking accepts
#: without a floor; the structured P blocks need pi_min > 0 and are refused here)
_SCENARIO_FORMS = {"exact": "exact", "paper": "paper", "structured_mu": "policy"}


def _resolve_engine(scenario: dict) -> dict:
    from sim.scenario.io import scenario_from_dict, to_plain

    scn = scenario_from_dict(scenario, source="study point")
    if scn.control.model != "empirical":
        raise ValueError(
            f"control.model = {scn.control.model!r}: the engine point needs 'empirical' "
            "(use point = 'paper-model' for the paper's model)"
        )
    if scn.control.fisher_form not in _SCENARIO_FORMS:
        raise ValueError(
            f"control.fisher_form = {scn.control.fisher_form!r} cannot be masked without a "
            f"floor pi_min; use one of {sorted(_SCENARIO_FORMS)}"
        )
    plain = to_plain(scn)
    plain.get("run", {}).pop("seed", None)  # the study's per-point seed replaces run.seed
    return json.loads(json.dumps(plain))  # tuples -> lists: the canonical, hashable form


def engine_point(scenario: dict, seed: int, analysis: dict) -> dict:
    """The engine point: the scenario's physics explores (sim.engine.engine.Engine.explore, for
    ``run.exploration_epochs`` epochs after ``warmup_epochs``), sim.analysis.empirical estimates the
    empirical MDP (Dirichlet prior ``control.dirichlet_prior_mode`` / ``dirichlet_prior``,
    chi ``control.chi_db``,
    rarely visited bins merged), then :func:`analyse_empirical` with the masking budget and
    Fisher form of the scenario's ``[control]``. The bin SINR used by the parametric fit is
    the bin centre of each reachable bin."""
    from sim.analysis.empirical import StateGrid, estimate_empirical_mdp, prior_alpha
    from sim.engine.engine import Engine
    from sim.scenario.io import scenario_from_dict

    settings = ENGINE_POINT.settings(analysis)
    data = copy.deepcopy(scenario)
    data.setdefault("run", {})["seed"] = int(seed) % (2**63)
    scn = scenario_from_dict(data, source="study point")
    eng = Engine(scn)
    eng.warm_up(int(settings["warmup_epochs"]))
    recs = eng.explore(scn.run.exploration_epochs, rule=scn.run.exploration)
    bins_seq = np.array([recs[0].state_bin] + [r.next_bin for r in recs])
    actions = np.array([r.action for r in recs] + [recs[-1].action])
    c = scn.control
    emp = estimate_empirical_mdp(
        bins_seq,
        actions,
        np.array([r.sinr_db for r in recs]),
        np.array([r.resource_cost for r in recs]),
        n_bins=c.n_states,
        action_labels=tuple(c.actions),
        alpha=prior_alpha(c),
        fallback_alpha=c.dirichlet_prior,
        chi=c.chi_db,
        min_pair_visits=int(settings["min_pair_visits"]),
    )
    grid = StateGrid(c.n_states, c.sinr_min_db, c.sinr_max_db)
    # the SINR that represents a bin (control.sinr_point; the fit of eq:Cost depends on it)
    bin_sinr = grid.centres_db if c.sinr_point == "centre" else grid.edges_db[:-1]
    settings = {
        **settings,
        "prior_alpha": emp.alpha,
        "masking_budget": c.masking.budget,
        "masking_form": _SCENARIO_FORMS[c.fisher_form],
    }
    rng_adv, rng_post = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)[1:]
    )
    out = analyse_empirical(
        emp.counts,
        emp.cost,
        bin_sinr[emp.bins],
        settings,
        rng_adversary=rng_adv,
        rng_posterior=rng_post,
    )
    out["quantities"]["reachable_states"] = float(emp.n_states)
    out["quantities"]["sinr_mean_db"] = _f(np.mean([r.sinr_db for r in recs]))
    out["details"]["bins"] = emp.bins.tolist()
    out["details"]["bin_visits"] = emp.bin_visits.tolist()
    return out


ENGINE_POINT = PointFunction(
    name="engine",
    quantities=(*COMMON_QUANTITIES, "reachable_states", "sinr_mean_db"),
    defaults={
        "adversary_epochs": ANALYSIS_DEFAULTS["adversary_epochs"],
        "posterior_draws": ANALYSIS_DEFAULTS["posterior_draws"],
        "min_pair_visits": 50,  # as mfrsim run (sim.analysis.run.run_scenario)
        "warmup_epochs": 8,  # 2 |U| for the default four actions, as mfrsim run
    },
    resolve=_resolve_engine,
    run=engine_point,
)

POINT_FUNCTIONS: dict[str, PointFunction] = {
    PAPER_POINT.name: PAPER_POINT,
    ENGINE_POINT.name: ENGINE_POINT,
}


def run_task(point: str, scenario: dict, seed: int, analysis: dict) -> dict:
    """Run one task (used by the executors; module-level so it pickles).

    Warnings raised inside the point (e.g. a solver's "solution may be inaccurate") are
    recorded, not shown: they go into the result's ``"warnings"`` list (category: message,
    sorted, deduplicated), so they reach the summary instead of a worker's stderr.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = POINT_FUNCTIONS[point].run(scenario, seed, analysis)
    result["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    return _json_safe(result)


def _json_safe(x: Any) -> Any:
    """Plain JSON values: numpy scalars/arrays to Python, non-finite floats to None (the
    point files are written with allow_nan=False)."""
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    return x
