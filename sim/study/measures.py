r"""What a study measures at one point, on top of the pipeline's empirical MDP and plans
(:mod:`sim.analysis.plans`; the same functions as ``mfrsim run``):

1. the plans' costs and log det F of the masked plan in every form (``control.FISHER_FORMS``,
   on the radar's model P_hat);
2. the adversary: a trajectory of ``adversary_epochs`` transitions sampled from (P_hat, masked
   plan), its count MLE and total-variation errors of the policy, P and A (unvisited rows
   scored as uniform, :func:`sim.analysis.closed_loop.adversary_view`);
3. the paper's parametric model fitted to the counts and costs (``control.fit_paper_model``);
4. comparable measures of what the adversary learns, valid when the number of states differs
   between points (docs/studies.md, "Comparable measures"): the per-parameter mean log
   eigenvalue of F, log det F / dim F (``info_per_param_<form>``, the log of the geometric
   mean eigenvalue); the CRB-implied mean TV error of mu and of P after ``adversary_epochs``
   observed epochs (``crb_tv_policy``, ``crb_tv_P``, :func:`adversary.crb_tv_mean`); the
   entropy rate of the observed state-action chain (``entropy_rate``, ``control.entropy``);
5. robustness: ``posterior_draws`` draws P^(d) ~ Dirichlet(counts + alpha); the masked
   *policy* mu is kept and its stationary occupation under P^(d) gives the cost
   c_hat . pi^(d) and log det F^(d) (form ``masking_form``) the plan would really have if the
   physics were P^(d): their spread across draws is the plan's sensitivity to the
   estimation error of P.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

import adversary
import control
from sim.analysis.closed_loop import adversary_view
from sim.analysis.plans import Plan, logdets

#: the scalar quantities every point reports
COMMON_QUANTITIES: tuple[str, ...] = (
    "plan_cost",
    "masked_cost",
    "masked_cost_ratio",
    "masking_converged",
    *(f"logdet_{k}" for k in control.FISHER_FORMS),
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
    *(f"info_per_param_{k}" for k in control.FISHER_FORMS if k != "paper"),
    "crb_tv_policy",
    "crb_tv_P",
    "entropy_rate",
    "fisher_states",
)
#: quantity names of study files written before the Fisher-form registry
LEGACY_QUANTITIES = {
    "logdet_policy": "logdet_structured_mu",
    "logdet_transition": "logdet_structured_p",
    "logdet_both": "logdet_structured_both",
}


def finite(x: Any) -> float | None:
    """A quantity's value: a float, or None where it is undefined (non-finite)."""
    x = float(x)
    return x if np.isfinite(x) else None


#: a fitted row with this much mass on one state has its K_i at the edge of the parameter
#: space: the likelihood keeps rising as |K_i| -> inf, and the finite K_i is where Newton
#: stopped, not an estimate
DEGENERATE_ROW = 1.0 - 1e-6


def fit_bounds(fit: control.PaperModelFit) -> dict:
    """Which fitted parameters sit at a bound, i.e. are not estimates: ``chi_at_bound``
    (chi at an end of its search interval, ``control.fit_costs``) and ``K_at_bound``, the
    states i whose K_i is unidentified (a visited row (u, i) of the fit degenerate, mass
    >= DEGENERATE_ROW on one state, or a non-finite standard error)."""
    tr = fit.transitions
    degenerate = (tr.P.max(axis=-1) >= DEGENERATE_ROW) & tr.visited  # (U, X)
    K_ok = np.isfinite(tr.K)
    bad = K_ok & (degenerate.any(axis=0) | ~np.isfinite(tr.K_se))
    return {
        "chi_at_bound": bool(fit.costs.at_bound),
        "K_at_bound": [int(i) for i in np.flatnonzero(bad)],
    }


def _fit_quantities(
    counts: np.ndarray, c_hat: np.ndarray, sinr_db: np.ndarray
) -> tuple[dict[str, float | None], dict]:
    names = ("tv_mean", "tv_max", "deviance_per_df", "p_value", "chi_db", "cost_r2", "K_max")
    try:
        fit = control.fit_paper_model(counts, c_hat, sinr_db)
    except ValueError as exc:  # e.g. one reachable state: eq:TransProb is then unidentifiable
        return {f"fit_{k}": None for k in names}, {"error": str(exc)}
    fs = fit.summary() | fit_bounds(fit)
    return {
        "fit_tv_mean": fs["tv_mean"],
        "fit_tv_max": fs["tv_max"],
        "fit_deviance_per_df": finite(fit.transitions.deviance / max(fit.transitions.df, 1)),
        "fit_p_value": fs["p_value"],
        "fit_chi_db": finite(fit.costs.chi_db),
        "fit_cost_r2": fs["cost_r2"],
        "fit_K_max": finite(np.nanmax(fit.transitions.K)),
    }, fs


def fisher_dimension(n_states: int, n_actions: int, fisher_form: str) -> int:
    """The number of free parameters of F in form ``fisher_form`` (the parameter order of
    ``control.fisher.fim``): M(M-1) entries of A (M = XU) for "exact"; X(U-1) for the mu
    block, XU(X-1) for the P block, their sum for both. "paper" is not the determinant of
    any FIM (control.fisher) and has no dimension: ValueError."""
    X, U = int(n_states), int(n_actions)
    form, block = control.FISHER_FORMS[control.canonical_form(fisher_form)]
    if form == "paper":
        raise ValueError("the paper's form (eq:detFIM1) is no FIM determinant: no dimension")
    if form == "exact":
        return X * U * (X * U - 1)
    n_mu, n_p = X * (U - 1), X * U * (X - 1)
    return {"policy": n_mu, "transition": n_p, "both": n_mu + n_p}[block]


def comparable_measures(
    mdp: control.MDP, masked: Plan, logdets_masked: Mapping[str, float], n_steps: int
) -> dict[str, float | None]:
    """Step 4 of the module doc for the masked plan on ``mdp``."""
    X, U = mdp.n_states, mdp.n_actions
    q: dict[str, float | None] = {}
    for k, v in logdets_masked.items():
        if k != "paper":
            dim = fisher_dimension(X, U, k)  # 0 for the P block of a one-state model
            q[f"info_per_param_{k}"] = finite(v / dim) if dim else None
    for comp, name in (("policy", "crb_tv_policy"), ("P", "crb_tv_P")):
        q[name] = finite(adversary.crb_tv_mean(mdp, masked.policy, n_steps, comp))
    q["entropy_rate"] = finite(control.entropy(masked.pi, mdp.P, "rate"))
    q["fisher_states"] = float(X)
    return q


def _robustness(
    counts: np.ndarray,
    alpha: float,
    c_hat: np.ndarray,
    mu: np.ndarray,
    fisher_form: str,
    draws: int,
    rng: np.random.Generator,
) -> dict[str, float | None]:
    Ps = np.maximum(control.dirichlet_draws(counts, alpha, rng, draws), 1e-300)
    form, block = control.FISHER_FORMS[fisher_form]
    costs, lds = np.empty(draws), np.empty(draws)
    for d in range(draws):
        pi_d = control.stationary_occupation(Ps[d], mu)
        costs[d] = np.sum(c_hat * pi_d)
        lds[d] = control.fisher.logdet(pi_d, Ps[d], form, block, check=False)
    ok = lds[np.isfinite(lds)]
    return {
        "robust_cost_std": finite(costs.std(ddof=1)),
        "robust_cost_rel_spread": finite(
            (np.quantile(costs, 0.95) - np.quantile(costs, 0.05)) / costs.mean()
        ),
        "robust_logdet_std": finite(ok.std(ddof=1)) if ok.size > 1 else None,
        "robust_logdet_q05": finite(np.quantile(ok, 0.05)) if ok.size else None,
        "robust_logdet_q95": finite(np.quantile(ok, 0.95)) if ok.size else None,
    }


def _truth_quantities(
    truth: control.MDP, plans: dict[str, Plan], fisher_form: str, logdet_hat: float | None
) -> dict[str, float | None]:
    mu = plans["masked"].policy
    pi_true = control.stationary_occupation(np.asarray(truth.P), mu)
    opt_true = control.solve_plan(truth).cost
    unmasked_true = control.stationary_occupation(np.asarray(truth.P), plans["unmasked"].policy)
    form, block = control.FISHER_FORMS[fisher_form]
    ld_true = control.fisher.logdet(pi_true, truth.P, form, block, check=False)
    return {
        "true_masked_cost_ratio": finite(np.sum(truth.c * pi_true) / opt_true),
        "true_plan_cost_ratio": finite(np.sum(truth.c * unmasked_true) / opt_true),
        "true_logdet": finite(ld_true),
        "logdet_bias": finite(logdet_hat - ld_true) if logdet_hat is not None else None,
    }


def measure(
    counts: np.ndarray,
    alpha: float,
    mdp: control.MDP,
    plans: dict[str, Plan],
    sinr_db: np.ndarray,
    settings: Mapping[str, Any],
    *,
    fisher_form: str,
    rng_adversary: np.random.Generator,
    rng_posterior: np.random.Generator,
    truth: control.MDP | None = None,
) -> dict:
    """Steps 1-4 of the module doc on the empirical MDP ``mdp`` (P_hat from ``counts``
    (U, X, X) under the Dirichlet concentration ``alpha``; c_hat) and its ``plans``.

    sinr_db : (X,) the SINR representing each state, for the parametric fit.
    truth : the true MDP when it is known (paper-model point): the masked *policy* is then
    also evaluated on it (quantities ``true_*``: its cost relative to the true optimum, its
    exact log det F, and the gap to the log det the radar computed on P_hat).
    Returns {"quantities": {name: float | None}, "details": {...}}.
    """
    counts = np.asarray(counts, dtype=float)
    c_hat = np.asarray(mdp.c)
    unmasked, masked = plans["unmasked"], plans["masked"]
    lds = logdets(plans, mdp.P)
    q: dict[str, float | None] = {
        "plan_cost": finite(unmasked.cost),
        "masked_cost": finite(np.sum(c_hat * masked.pi)),
        "masked_cost_ratio": finite(np.sum(c_hat * masked.pi) / unmasked.cost),
        "masking_converged": float(masked.converged),
    }
    q.update({f"logdet_{k}": finite(v) for k, v in lds["masked"].items()})
    traj = adversary.sample_trajectory(
        mdp, masked.policy, int(settings["adversary_epochs"]), rng_adversary
    )
    err = adversary_view(traj.states, traj.actions, mdp.P, masked.policy).error
    q["adversary_tv_policy"] = finite(err.policy.tv_mean)
    q["adversary_tv_P"] = finite(err.P.tv_mean)
    q["adversary_tv_A"] = finite(err.A.tv_mean)
    n_adv = int(settings["adversary_epochs"])
    q.update(comparable_measures(mdp, masked, lds["masked"], max(n_adv, 1)))
    fit_q, fs = _fit_quantities(counts, c_hat, sinr_db)
    q.update(fit_q)
    q.update(
        _robustness(
            counts,
            alpha,
            c_hat,
            masked.policy,
            fisher_form,
            int(settings["posterior_draws"]),
            rng_posterior,
        )
    )
    q["min_visits"] = finite(counts.sum(axis=-1).min())
    if truth is not None:
        q.update(_truth_quantities(truth, plans, fisher_form, q[f"logdet_{fisher_form}"]))
    details = {
        "sinr_db": [float(s) for s in sinr_db],
        "visits": counts.sum(axis=-1).T.astype(int).tolist(),
        "counts": counts.astype(int).tolist(),  # (U, X, X) behind every estimate
        "plans": {
            k: {
                "policy": p.policy,
                "occupation": p.pi,
                "cost": p.cost,
                "logdet": lds[k],
                "info": p.info,
            }
            for k, p in plans.items()
        },
        "fit": fs,
    }
    return {"quantities": q, "details": details}
