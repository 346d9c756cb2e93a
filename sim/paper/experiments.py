r"""Reproduction of the paper's numerical section (Sec. V, "Numerical Results").

:func:`run_paper` computes, for the paper's model (control.paper_model, eq:Cost,
eq:TransProb), every figure and table of Sec. V and writes PNGs, CSVs and a JSON summary:

* Fig. FIMvPert (``fimvpert``): log det F against the relative cost perturbation, one line
  per chi. The library's objective (exact log det F, budget front by the convex–concave
  procedure) is panel (a); panel (b) is the paper's form eq:detFIM1 along its own budget
  front, with the points of eq:ECCMLog1 solved as printed (gamma log prod pi_X,
  gamma = 1e-3 .. 1e-1 as in the paper).
* Table "Masked Sensing Plan" (``table``): the plan at a 20 % cost budget, chi = 10, under
  each Fisher form (exact, paper, structured_mu), by the default solver (CCP), by SLSQP
  multistart (best of N) and by the multistart's averaged policy (the paper's procedure).
  Also the printed table's own cost perturbation and log det under chi = 10.
* Figs. StateAction (``state_action``): Algorithm 1 (eq:ECCMLogCost) over the paper's
  gamma1 x gamma2 grid.
* Figs. TransMat (``transition``): Algorithm 2 (eq:ECCMLogTransition) over the paper's grid.
* Fig. Comparison (``comparison``): the adversary's count-MLE error on P (the paper's l1
  sum, unvisited rows scored as uniform and, separately, excluded) against the number of
  observed transitions, for the LP plan and for Fisher-masked and maximum-entropy plans at
  the same cost budget.

Every figure and CSV row names the objective it uses ("objective" column). Summaries hold
results only (no times, no absolute paths), numbers rounded to DIGITS significant digits:
the same config gives the same files.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

import adversary
import control
from sim.jsonio import write_json
from sim.paper import plots as paper_plots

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

#: Fisher forms of the Table (control.fisher.FORMS names; the well-posed masking forms).
TABLE_FORMS: tuple[str, ...] = ("exact", "paper", "structured_mu")
COMPARISON_PLANS: tuple[str, ...] = ("lp", "fisher-exact", "fisher-paper", "maxent")


@dataclass(frozen=True)
class PaperRunConfig:
    """What :func:`run_paper` computes (defaults: the full run).

    chis : chi values of Fig. FIMvPert [dB]; n_front : budgets per front.
    log1_gammas : gamma values of eq:ECCMLog1 as printed (the paper: 1e-3 .. 1e-1).
    table_budget, table_chi : the Table's budget (relative) and chi.
    n_starts : SLSQP multistart starts per form (form -> N; forms of TABLE_FORMS, older
        spellings such as "structured-policy" read by control.canonical_form).
    cost_gamma1, cost_gamma2 : Algorithm 1 grid (the paper: 1e-2..1e2 and 1e-3..1e3; gamma2
        here also spans three decades below, where the exact form's scale trades).
    trans_gamma1, trans_gamma2 : Algorithm 2 grid (the paper: 1e-4..1e1 and 1e-5..1e1).
    fisher : Fisher term of Algorithms 1 and 2 ("exact", "paper" or "literal").
    comparison_budget, sample_sizes, n_reps : Fig. Comparison.
    seed : root seed (np.random.SeedSequence) of the multistarts and the trajectories.
    """

    chis: tuple[float, ...] = (5.0, 10.0, 20.0)
    n_front: int = 12
    log1_gammas: tuple[float, ...] = tuple(np.geomspace(1e-3, 1e-1, 9).round(12))
    table_budget: float = 0.2
    table_chi: float = 10.0
    n_starts: tuple[tuple[str, int], ...] = (("exact", 30), ("paper", 200), ("structured_mu", 30))
    cost_gamma1: tuple[float, ...] = (1e-2, 1e-1, 1.0, 1e1, 1e2)
    cost_gamma2: tuple[float, ...] = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3)
    trans_gamma1: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1)
    trans_gamma2: tuple[float, ...] = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1)
    fisher: str = "exact"
    comparison_budget: float = 0.2
    sample_sizes: tuple[int, ...] = (100, 300, 1000, 3000, 10000, 30000, 100000)
    n_reps: int = 100
    seed: int = 2024

    def __post_init__(self) -> None:
        if self.fisher not in ("exact", "paper", "literal"):
            raise ValueError(f"fisher = {self.fisher!r}; expected 'exact', 'paper', 'literal'")
        for name in ("table_budget", "comparison_budget", "table_chi"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"PaperRunConfig: {name} = {v!r} must be > 0")
        if self.n_front < 2 or self.n_reps < 1:
            raise ValueError(f"n_front = {self.n_front} must be >= 2, n_reps = {self.n_reps} >= 1")
        for name in (
            "chis",
            "log1_gammas",
            "cost_gamma1",
            "cost_gamma2",
            "trans_gamma1",
            "trans_gamma2",
            "sample_sizes",
        ):
            vals = getattr(self, name)
            if len(vals) == 0 or any(not (np.isfinite(v) and v > 0) for v in vals):
                raise ValueError(f"PaperRunConfig: {name} = {vals!r} must be positive values")
        starts = []
        for form, n in self.n_starts:
            try:
                name = control.canonical_form(form)
            except ValueError as exc:
                raise ValueError(f"PaperRunConfig: n_starts entry {(form, n)!r}: {exc}") from exc
            if name not in TABLE_FORMS or int(n) < 1:
                raise ValueError(
                    f"PaperRunConfig: n_starts entry {(form, n)!r} is invalid: the form must "
                    f"be one of {TABLE_FORMS} and N >= 1"
                )
            starts.append((name, int(n)))
        object.__setattr__(self, "n_starts", tuple(starts))

    def n_tasks(self) -> int:
        """Units of work (for the progress bar)."""
        return (
            len(self.chis) * (2 * self.n_front + len(self.log1_gammas))
            + 3 * len(TABLE_FORMS)
            + 1
            + len(self.cost_gamma1) * len(self.cost_gamma2)
            + len(self.trans_gamma1) * len(self.trans_gamma2)
            + len(COMPARISON_PLANS) * len(self.sample_sizes)
        )


def quick_config(**overrides) -> PaperRunConfig:
    """A small run with every output (CI; under a minute)."""
    kw = dict(
        chis=(5.0, 10.0, 20.0),
        n_front=4,
        log1_gammas=(1e-3, 1e-2, 1e-1),
        n_starts=(("exact", 2), ("paper", 5), ("structured_mu", 2)),
        cost_gamma1=(1e-2, 1.0),
        cost_gamma2=(1e-3, 1e-1, 1e1),
        trans_gamma1=(1e-3, 1e-1),
        trans_gamma2=(1e-4, 1e-2),
        sample_sizes=(100, 1000, 10000),
        n_reps=5,
    )
    kw.update(overrides)
    return PaperRunConfig(**kw)


Tick = Callable[[str], None]


def _none(_: str) -> None:
    return None


#: Significant digits kept in the CSVs and the summary: multithreaded BLAS can change the
#: last bits of a solve, and the same seed must give the same files.
DIGITS = 12


def _round(x: float) -> float:
    return float(f"{x:.{DIGITS}g}")


def _f(x) -> float | str | None:
    """JSON-safe float rounded to DIGITS (None for NaN; +-inf kept as strings)."""
    x = float(x)
    if np.isnan(x):
        return None
    if np.isinf(x):
        return "inf" if x > 0 else "-inf"
    return _round(x)


def _model(chi: float):
    mdp = control.paper_model(chi=chi)
    return mdp, control.solve_plan(mdp)


# --- Fig. FIMvPert ---------------------------------------------------------------------------
def fimvpert(cfg: PaperRunConfig, tick: Tick = _none) -> list[dict]:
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
def masked_plan_table(cfg: PaperRunConfig, tick: Tick = _none) -> tuple[list[dict], dict]:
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
def state_action_sweep(cfg: PaperRunConfig, tick: Tick = _none) -> list[dict]:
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
def transition_sweep(cfg: PaperRunConfig, tick: Tick = _none) -> list[dict]:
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


def comparison(cfg: PaperRunConfig, tick: Tick = _none) -> tuple[list[dict], dict]:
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


# --- the whole run ---------------------------------------------------------------------------
def write_csv(path: Path, rows: list[dict]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(_round(v)) if isinstance(v, float) else v) for k, v in r.items()})


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float | np.floating):
        return _f(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


OUTPUTS: tuple[str, ...] = (
    "fig_fimvpert.png",
    "fimvpert.csv",
    "table_masked_plan.csv",
    "table_masked_plan.md",
    "fig_state_action.png",
    "state_action.csv",
    "fig_transition.png",
    "transition.csv",
    "fig_comparison.png",
    "comparison.csv",
    "summary.json",
)


def run_paper(out: Path, cfg: PaperRunConfig, *, tick: Tick = _none) -> dict:
    """Compute every section, write :data:`OUTPUTS` into ``out`` and return the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fim = fimvpert(cfg, tick)
    write_csv(out / "fimvpert.csv", fim)
    paper_plots.plot_fimvpert(fim, out / "fig_fimvpert.png")
    table_rows, table = masked_plan_table(cfg, tick)
    write_csv(out / "table_masked_plan.csv", table_rows)
    (out / "table_masked_plan.md").write_text(paper_plots.table_markdown(table_rows))
    sa = state_action_sweep(cfg, tick)
    write_csv(out / "state_action.csv", sa)
    paper_plots.plot_sweep(sa, out / "fig_state_action.png", kind="state_action")
    tr = transition_sweep(cfg, tick)
    write_csv(out / "transition.csv", tr)
    paper_plots.plot_sweep(tr, out / "fig_transition.png", kind="transition")
    cmp_rows, cmp_meta = comparison(cfg, tick)
    write_csv(out / "comparison.csv", cmp_rows)
    paper_plots.plot_comparison(cmp_rows, out / "fig_comparison.png")
    summary = {
        "config": {k: v for k, v in asdict(cfg).items()},
        "default_objective": "library: gamma * log det F (exact form); paper-literal values "
        "are reported beside in the CSVs (literal_* columns)",
        "fimvpert": {"rows": len(fim), "by_chi": _fim_summary(fim)},
        "table": table,
        "state_action": {
            "rows": sa,
            "all_monotone": all(r["monotone"] for r in sa),
            "all_converged": all(r["converged"] for r in sa),
        },
        "transition": {
            "rows": tr,
            "all_monotone": all(r["monotone"] for r in tr),
            "all_converged": all(r["converged"] for r in tr),
        },
        "comparison": {
            "plans": cmp_meta,
            "rows": cmp_rows,
            "unvisited_conventions": {
                "uniform": "an unvisited row (i,u) of P is scored as the uniform "
                "guess 1/|X|; every row enters the l1 sum",
                "exclude": "unvisited rows are left out of the sum (counted in "
                "mean_unvisited_rows_P)",
            },
            "metric": "sum over rows (u,i) of ||P_hat(u)[i] - P(u)[i]||_1 (the "
            "paper's plotted sum; total variation is half of it)",
        },
        "outputs": list(OUTPUTS),
    }
    summary = _jsonable(summary)
    write_json(out / "summary.json", summary)
    return summary


def _fim_summary(rows: list[dict]) -> dict:
    out = {}
    for r in rows:
        key = f"chi={r['chi']:g}"
        d = out.setdefault(key, {})
        lst = d.setdefault(r["objective"], [])
        lst.append(
            {
                "cost_perturbation": r["cost_perturbation"],
                "cost_increase": r["cost_increase"],
                "logdet_exact": r["logdet_exact"],
                "logdet_paper": r["logdet_paper"],
                "n_randomised_states": r["n_randomised_states"],
                "converged": r["converged"],
            }
        )
    return out
