r"""The sections of the paper's numerical section (Sec. V, "Numerical Results"), each
computed for the paper's model (control.paper_model, eq:Cost, eq:TransProb) and returned as
rows (one dict per CSV row; :func:`sim.paper.experiments.run_paper` writes them):

* Fig. FIMvPert (:func:`fimvpert`): log det F against the relative cost perturbation, one
  line per chi. The library's objective (exact log det F, budget front by the
  convex–concave procedure) is panel (a); panel (b) is the paper's form eq:detFIM1 along its
  own budget front, with the points of eq:ECCMLog1 solved as printed (gamma log prod pi_X,
  gamma = 1e-3 .. 1e-1 as in the paper).
* Table "Masked Sensing Plan" (:func:`masked_plan_table`): the plan at a 20 % cost budget,
  chi = 10, under each Fisher form (exact, paper, structured_mu), by the default solver
  (CCP), by SLSQP multistart (best of N) and by the multistart's averaged policy (the
  paper's procedure). Also the printed table's own cost perturbation and log det under
  chi = 10 (:func:`printed_table_evaluation`).
* Figs. StateAction (:func:`state_action_sweep`): Algorithm 1 (eq:ECCMLogCost) over the
  paper's gamma1 x gamma2 grid.
* Figs. TransMat (:func:`transition_sweep`): Algorithm 2 (eq:ECCMLogTransition) over the
  paper's grid.
* Fig. Comparison (:func:`comparison`, its plans by :func:`comparison_plans`): the
  adversary's count-MLE error on P (the paper's l1 sum, unvisited rows scored as uniform
  and, separately, excluded) against the number of observed transitions, for the LP plan
  and for Fisher-masked and maximum-entropy plans at the same cost budget.

Every row names the objective it uses ("objective" column).
"""

from __future__ import annotations

import numpy as np

import adversary
import control
from sim.paper.config import COMPARISON_PLANS, TABLE_FORMS, PaperRunConfig, Tick, no_tick

#: The printed Table "Masked Sensing Plan" (paper Sec. V-A, chi = 10, ~20 % perturbation):
#: rows are the SINR bins 0-3.5 ... 31.5-35 dB, columns Fine Scanning, Coarse Scanning,
#: Fine Tracking, Coarse Tracking.
PRINTED_TABLE = np.array([
    [0.0090, 0.0309, 0.0061, 0.9539],
    [0.0214, 0.0330, 0.0212, 0.9245],
    [0.0384, 0.0492, 0.0429, 0.8695],
    [0.0586, 0.0602, 0.0568, 0.8244],
    [0.0657, 0.0701, 0.0684, 0.7958],
    [0.0745, 0.0778, 0.0770, 0.7707],
    [0.0833, 0.0842, 0.0843, 0.7481],
    [0.0875, 0.0919, 0.0919, 0.7287],
    [0.0932, 0.0956, 0.0966, 0.7146],
    [0.0975, 0.0998, 0.0997, 0.7031],
])  # fmt: skip


def _model(chi: float):
    mdp = control.paper_model(chi=chi)
    return mdp, control.solve_plan(mdp)


# --- Fig. FIMvPert ---------------------------------------------------------------------------
def fimvpert(cfg: PaperRunConfig, tick: Tick = no_tick) -> list[dict]:
    """Rows: chi, objective, budget, gamma, cost_perturbation (relative), cost_increase
    (absolute, c0 . pi - c0 . pi0), log det (exact, paper),
    literal eq:ECCMLog1 Fisher term sum log pi_X, kkt_residual, converged."""
    rows = []
    for chi in cfg.chis:
        mdp, plan = _model(chi)
        for form, label in (
            ("exact", "library exact log det F (budget, CCP)"),
            ("paper", "library paper-form eq:detFIM1 (budget, CCP)"),
        ):
            prob = control.MaskingProblem(mdp, plan.pi, fisher_form=form)
            budgets = prob.b_max * np.geomspace(1e-2, 1.0, cfg.n_front)
            warm = None
            for b in budgets:
                r = prob.solve_budget(b, warm_start=warm)
                warm = r.pi
                rows.append(_fim_row(chi, label, r, b, r.gamma))
                tick("FIMvPert")
        prob = control.MaskingProblem(mdp, plan.pi, coefficients=(1.0, 0.0))
        for g in cfg.log1_gammas:
            r = prob.solve_gamma(g)
            rows.append(_fim_row(chi, "literal eq:ECCMLog1 (gamma, CCP)", r, np.nan, g))
            tick("FIMvPert")
    return rows


def _fim_row(chi, objective, r, budget, gamma) -> dict:
    return {
        "chi": chi,
        "objective": objective,
        "budget": float(budget),
        "gamma": float(gamma),
        "cost_perturbation": r.cost_perturbation,
        "cost_increase": r.cost - r.cost / (1.0 + r.cost_perturbation),
        "logdet_exact": r.logdet_forms["exact"],
        "logdet_paper": r.logdet_forms["paper"],
        "literal_fisher_sum_log_piX": float(np.sum(np.log(r.pi.sum(axis=1)))),
        "n_randomised_states": int(np.sum(r.policy.max(axis=1) < 1 - 1e-6)),
        "kkt_residual": r.kkt_residual,
        "converged": bool(r.converged),
    }


# --- Table "Masked Sensing Plan" -------------------------------------------------------------
def masked_plan_table(cfg: PaperRunConfig, tick: Tick = no_tick) -> tuple[list[dict], dict]:
    """Rows per (form, method, state): policy and plan numbers; plus the printed table's
    evaluation. Methods: "ccp" (default solver), "slsqp-best-of-N", "slsqp-average-of-N"."""
    mdp, plan = _model(cfg.table_chi)
    n_starts = dict(cfg.n_starts)
    seeds = np.random.SeedSequence([cfg.seed, 1]).spawn(len(TABLE_FORMS))
    rows, plans = [], {}
    for form, ss in zip(TABLE_FORMS, seeds, strict=True):
        prob = control.MaskingProblem(mdp, plan.pi, fisher_form=form)
        budget = min(cfg.table_budget, prob.b_max)
        res = {"ccp": prob.solve_budget(budget)}
        tick("Table")
        N = n_starts.get(form, 1)
        ms = control.masking_multistart(
            prob, rng=np.random.default_rng(ss), budget=budget, n_starts=N
        )
        tick("Table")
        res[f"slsqp-best-of-{N}"] = ms.best
        res[f"slsqp-average-of-{ms.n_converged}"] = ms.averaged
        tick("Table")
        for method, r in res.items():
            plans[(form, method)] = {
                "form": form,
                "method": method,
                "budget": budget,
                "cost_perturbation": r.cost_perturbation,
                "logdet_form": r.logdet,
                "logdet_exact": r.logdet_forms["exact"],
                "logdet_paper": r.logdet_forms["paper"],
                "kkt_residual": r.kkt_residual,
                "converged": bool(r.converged),
                "n_randomised_states": int(np.sum(r.policy.max(axis=1) < 1 - 1e-6)),
                "policy": r.policy.tolist(),
            }
            for i in range(mdp.n_states):
                rows.append(
                    {
                        "form": form,
                        "method": method,
                        "state": mdp.state_labels[i],
                        **{a: float(r.policy[i, u]) for u, a in enumerate(mdp.action_labels)},
                        "cost_perturbation": r.cost_perturbation,
                        "logdet_exact": r.logdet_forms["exact"],
                    }
                )
    printed = printed_table_evaluation(cfg.table_chi)
    for i in range(mdp.n_states):
        rows.append(
            {
                "form": "printed",
                "method": "paper Table:RandomPolicy",
                "state": mdp.state_labels[i],
                **{a: float(PRINTED_TABLE[i, u]) for u, a in enumerate(mdp.action_labels)},
                "cost_perturbation": printed["centre"]["cost_perturbation"],
                "logdet_exact": printed["centre"]["logdet_exact"],
            }
        )
    tick("Table")
    return rows, {
        "plans": list(plans.values()),
        "printed_table": printed,
        "unmasked_cost": plan.cost,
    }


def printed_table_evaluation(chi: float) -> dict:
    """The printed table's policy evaluated on the paper's model with ``chi``, for both
    bin-SINR conventions: cost perturbation relative to the LP plan, log det F per form."""
    out = {}
    for point in control.paper.SINR_POINTS:
        mdp = control.paper_model(chi=chi, sinr_point=point)
        plan = control.solve_plan(mdp)
        mu = PRINTED_TABLE / PRINTED_TABLE.sum(axis=1, keepdims=True)  # rows sum to 1 +- 1e-4
        pi = control.stationary_occupation(mdp.P, mu)
        cost = float(np.sum(mdp.c * pi))
        forms = control.logdet_table(pi, mdp.P)
        out[point] = {
            "cost": cost,
            "unmasked_cost": plan.cost,
            "cost_perturbation": (cost - plan.cost) / plan.cost,
            "logdet_exact": forms["exact"],
            "logdet_paper": forms["paper"],
            "row_sums_max_error": float(np.max(np.abs(PRINTED_TABLE.sum(1) - 1))),
        }
    return out


def _descent_row(r, equation: str, g1: float, g2: float) -> dict:
    """The fields both block coordinate descents (Algorithms 1 and 2) report."""
    return {
        "objective": f"{equation} with gamma2 * {r.term}",
        "gamma1": g1,
        "gamma2": g2,
        "objective_value": r.objective,
        "literal_objective_value": r.literal.total,
        "cost_perturbation": r.cost_perturbation,
        "logdet_exact": r.logdet_forms["exact"],
        "logdet_paper": r.logdet_forms["paper"],
        "iterations": r.iterations,
        "monotone": bool(np.all(np.diff(r.history) <= 1e-9 * max(1.0, abs(r.objective)))),
        "converged": r.converged,
    }


# --- Figs. StateAction (Algorithm 1) -----------------------------------------------------------
def state_action_sweep(cfg: PaperRunConfig, tick: Tick = no_tick) -> list[dict]:
    mdp, plan = _model(cfg.table_chi)
    rows = []
    for g1 in cfg.cost_gamma1:
        for g2 in cfg.cost_gamma2:
            r = control.mask_costs(mdp, plan.pi, gamma1=g1, gamma2=g2, fisher=cfg.fisher)
            rows.append(
                _descent_row(r, "eq:ECCMLogCost", g1, g2)
                | {
                    "perturbed_cost_gap": r.perturbed_cost_gap,
                    "cost_change": r.cost_change,
                    "min_cost": float(r.c.min()),
                    "residual": r.residual,
                }
            )
            tick("StateAction")
    return rows


# --- Figs. TransMat (Algorithm 2) --------------------------------------------------------------
def transition_sweep(cfg: PaperRunConfig, tick: Tick = no_tick) -> list[dict]:
    mdp, plan = _model(cfg.table_chi)
    rows = []
    for g1 in cfg.trans_gamma1:
        for g2 in cfg.trans_gamma2:
            r = control.mask_transitions(mdp, plan.pi, gamma1=g1, gamma2=g2, fisher=cfg.fisher)
            rows.append(
                _descent_row(r, "eq:ECCMLogTransition", g1, g2)
                | {
                    "transition_perturbation_l1": r.transition_perturbation,
                    "min_P": r.min_P,
                    "balance_gap": r.balance_gap,
                    "residual_block": r.residual,
                    "residual_joint": r.residual_joint,
                }
            )
            tick("TransMat")
    return rows


# --- Fig. Comparison -------------------------------------------------------------------------
def comparison_plans(cfg: PaperRunConfig) -> dict[str, dict]:
    """The compared plans at chi = table_chi: LP, Fisher (exact, paper) and max-entropy
    (occupation entropy, Savas et al. 2020) at ``comparison_budget``."""
    mdp, plan = _model(cfg.table_chi)
    out = {
        "lp": {"policy": plan.policy, "cost_perturbation": 0.0, "objective": "eq:LPPrim (unmasked)"}
    }
    for form in ("exact", "paper"):
        prob = control.MaskingProblem(mdp, plan.pi, fisher_form=form)
        r = prob.solve_budget(min(cfg.comparison_budget, prob.b_max))
        out[f"fisher-{form}"] = {
            "policy": r.policy,
            "cost_perturbation": r.cost_perturbation,
            "objective": f"min log det F ({form}) at budget",
        }
    m = control.max_entropy_plan(mdp, plan.pi, cfg.comparison_budget)
    out["maxent"] = {
        "policy": m.policy,
        "cost_perturbation": m.cost_perturbation,
        "objective": "max occupation entropy at budget",
    }
    return out


def comparison(cfg: PaperRunConfig, tick: Tick = no_tick) -> tuple[list[dict], dict]:
    mdp, _ = _model(cfg.table_chi)
    plans = comparison_plans(cfg)
    root = np.random.SeedSequence([cfg.seed, 2])
    rows = []
    for name, ss in zip(COMPARISON_PLANS, root.spawn(len(COMPARISON_PLANS)), strict=True):
        mu = plans[name]["policy"]
        truth = adversary.TrueModel(mdp.P, mu)
        for n, ss_n in zip(cfg.sample_sizes, ss.spawn(len(cfg.sample_sizes)), strict=True):
            errs = {"uniform": [], "exclude": []}
            unvisited = []
            for ss_r in ss_n.spawn(cfg.n_reps):
                traj = adversary.sample_trajectory(mdp, mu, int(n), np.random.default_rng(ss_r))
                est = adversary.estimate_mle(traj, mdp.n_states, mdp.n_actions)
                for conv in errs:
                    rep = adversary.estimation_error(est, truth, unvisited=conv)
                    errs[conv].append(rep.P.l1_sum)
                unvisited.append(rep.P.n_unvisited)
            row = {
                "plan": name,
                "objective": plans[name]["objective"],
                "cost_perturbation": plans[name]["cost_perturbation"],
                "n": int(n),
                "n_reps": cfg.n_reps,
                "mean_unvisited_rows_P": float(np.mean(unvisited)),
            }
            for conv, v in errs.items():
                row[f"l1_P_{conv}_mean"] = float(np.mean(v))
                row[f"l1_P_{conv}_std"] = float(np.std(v, ddof=1)) if len(v) > 1 else 0.0
            rows.append(row)
            tick("Comparison")
    meta = {
        name: {
            "cost_perturbation": p["cost_perturbation"],
            "objective": p["objective"],
            "policy": np.asarray(p["policy"]).tolist(),
        }
        for name, p in plans.items()
    }
    return rows, meta
