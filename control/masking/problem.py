r"""Masked sensing plans: minimise the adversary's Fisher information (eq:ECCMLog1, DESIGN §5).

Two ways to pose the total-cost perturbation problem over the occupation polytope Pi:

* budget (what users think in, "20 % more cost"):
      min_{pi in Pi} L(pi)   s.t.  c0 . pi <= (1 + b) c0 . pi0,
  with L = scale * log det F(form) = a sum_j log pi_X(j) + b_L sum log pi(i,u) + kappa;
  the constraint's multiplier lambda = -dL*/d(cost) is reported, and with it the gamma of
  eq:ECCMLog1 at which this plan is stationary: gamma = 2 (c0 . pi - c0 . pi0) / lambda.
* gamma (eq:ECCMLog1 with the library's scaling):
      min_{pi in Pi} (c0 . (pi - pi0))^2 + gamma L(pi).

Solver (``solver=``): the convex–concave procedure from documented starts, its steps
solved by Newton's method on the problem's structure (:mod:`control.masking.barrier`,
"newton", the default) or by cvxpy + Clarabel (:mod:`control.masking.ccp`, "clarabel", the
earlier route, kept for comparison); each run ends with the Newton polish
(:mod:`control.masking.polish`). Starts, keeping the best: "pi0" (linearise the concave
part at the unmasked plan), "uniform" (at the uniform-policy plan), "warm" (a caller's
point, e.g. the previous point of a front), "random-k" (plans of seeded random policies)
and, for a DC objective in budget form, "paper" (the answer of the concave sum_j log pi_X
problem at the same budget). For a concave L (b_L = 0: the paper's form) every CCP step
is an LP and each run ends with :func:`control.masking.edges.edge_search`. Every result
carries a KKT residual computed afresh from the gradient at the answer
(:func:`control.masking.result.kkt_residual`).

Forms (registry names of :data:`control.fisher.FORMS`): "exact" (default), "paper",
"structured_mu" (structured, block "policy"). "structured_p" and "structured_both" have
b_L > 0: log det -> -inf as the plan becomes deterministic, so their minimiser is the
unmasked plan itself; they are accepted only with a floor pi >= pi_min > 0, and the result
says whether the floor binds.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cached_property

import numpy as np
from scipy.optimize import linprog

from .. import fisher
from ..fisher import logdet_table
from ..mdp import MDP
from .barrier import BarrierCCPSolver, LPCCPSolver, barrier_applicable, lp_applicable
from .ccp import CCPSolver
from .common import (
    DC,
    check_pi0,
    dc_coefficients,
    occupation_from_policy,
    polytope,
    uniform_policy_plan,
)
from .edges import edge_search, edge_search_gamma
from .polish import ccp_then_polish
from .result import ACTIVE_TOL, KKT_TOL, MaskingResult, kkt_residual

#: Extra random CCP starts for a concave objective, and their fixed seed.
CONCAVE_RANDOM_STARTS = 10
DC_RANDOM_STARTS = 4
#: Up to this X*U the "paper" start uses the concave problem's random starts too.
PAPER_START_FULL_N = 100
#: The front's forward pass adds the "paper" start at every this many points.
FRONT_PAPER_EVERY = 5
RANDOM_START_SEED = 20200407
#: Solvers of the budget problem: "newton" (default: CCP steps by barrier Newton,
#: :mod:`control.masking.barrier`, and the block-structured KKT polish) and "clarabel" (the
#: CCP steps as cvxpy + Clarabel exponential-cone programs and the dense polish).
SOLVERS = ("newton", "clarabel")


class MaskingProblem:
    """eq:ECCMLog1 for one MDP, unmasked plan and Fisher form; solve by budget or by gamma.

    mdp : the MDP (P, c0). pi0 : (X, U) the unmasked plan (a vertex from eq:LPPrim).
    form, block : the Fisher form (:func:`control.fisher.logdet_coefficients`; default
        "exact", "both").
    fisher_form : instead of form and block, a name of the registry
        :data:`control.fisher.FORMS` ("exact", "paper", "structured_mu", ...; older
        spellings such as "structured-policy" are read by :func:`control.fisher.canonical_form`).
    coefficients : (a, b) to use instead of the form's, e.g. (1, 0) for eq:ECCMLog1 as
        printed; kappa is then 0 and ``form`` is reported as "custom".
    scale : multiplies the form's coefficients.
    pi_min : floor on pi(i,u); required (> 0) when b > 0 (ill-posed otherwise).
    n_random_starts : extra CCP starts, the plans of Dirichlet(1) random policies drawn
        from the fixed seed RANDOM_START_SEED (reproducible); default CONCAVE_RANDOM_STARTS
        for the concave (paper's) form, DC_RANDOM_STARTS otherwise (both have local optima).
    solver : "newton" (default) or "clarabel" (:data:`SOLVERS`): how the budget problem's
        CCP steps and polish are solved; gamma mode and floors pi_min > 0 use Clarabel's
        steps in both. The two routes take the same CCP steps up to the subproblem solver's
        accuracy (the Newton steps are exact to ~1e-12; Clarabel's first step from a vertex
        such as pi0 can be off by 1e-5 in its objective, which can lead to another basin).
    """

    def __init__(
        self,
        mdp: MDP,
        pi0: np.ndarray,
        *,
        form: str | None = None,
        block: str | None = None,
        fisher_form: str | None = None,
        coefficients: tuple[float, float] | None = None,
        scale: float = 1.0,
        pi_min: float = 0.0,
        n_random_starts: int | None = None,
        solver: str = "newton",
    ) -> None:
        if solver not in SOLVERS:
            raise ValueError(f"solver = {solver!r} must be one of {SOLVERS}")
        self.solver = solver
        self.mdp = mdp
        self.pi0, self.cost0 = check_pi0(mdp, pi0)
        if fisher_form is not None:
            if form is not None or block is not None:
                raise ValueError(
                    f"give the Fisher form either as fisher_form = {fisher_form!r} or as form "
                    f"and block, not both (form = {form!r}, block = {block!r})"
                )
            form, block = fisher.FORMS[fisher.canonical_form(fisher_form)]
        form, block = form or "exact", block or "both"
        if coefficients is None:
            self.dc = dc_coefficients(mdp.P, form, block, scale=scale)
        else:
            a, b = (float(v) for v in coefficients)
            self.dc, form, block = DC(a, b, 0.0), "custom", "-"
        self.form, self.block = form, block
        if not (np.isfinite(pi_min) and 0.0 <= pi_min < 1.0 / (mdp.n_states * mdp.n_actions)):
            raise ValueError(
                f"pi_min = {pi_min!r} must be in [0, 1/(X U)) = [0, "
                f"{1.0 / (mdp.n_states * mdp.n_actions):.4g})"
            )
        if self.dc.b > 0 and pi_min == 0.0:
            raise ValueError(
                f"Fisher form {form!r} block {block!r} is ill-posed for masking: its "
                f"coefficient b = {self.dc.b:g} > 0 on sum log pi(i,u) sends log det F to -inf "
                "as the plan becomes deterministic, so its minimiser is the unmasked plan "
                "itself; give a floor pi_min > 0 (its activity is reported) or use the form "
                "'exact', 'paper' or 'structured_mu' (block 'policy')"
            )
        self.pi_min = float(pi_min)
        self.poly = polytope(mdp)
        if np.any(mdp.P <= 0) and self.dc.a > 0:
            self._check_states_always_visited()
        self.concave = self.dc.b == 0.0 and self.dc.a > 0.0 and self.pi_min == 0.0
        # the Newton route: CCP steps by barrier Newton, block-structured polish
        fast = solver == "newton"
        if fast and barrier_applicable(self.dc, "budget", self.pi_min):
            self._budget_solver = BarrierCCPSolver(
                self.poly,
                self.dc,
                cost0=self.cost0,
                pi0=self.pi0,
                interior=uniform_policy_plan(mdp),
            )
        elif fast and lp_applicable(self.dc, "budget", self.pi_min):
            self._budget_solver = LPCCPSolver(self.poly, self.dc, cost0=self.cost0, P=mdp.P)
        else:
            self._budget_solver = CCPSolver(
                self.poly, self.dc, cost0=self.cost0, mode="budget", pi_min=self.pi_min
            )
        self._structured = fast
        self._gamma_solver: CCPSolver | None = None
        self._paper_problem: MaskingProblem | None = None
        self._starts = {
            "pi0": self.pi0.ravel(),
            "uniform": uniform_policy_plan(mdp).ravel(),
        }
        if n_random_starts is None:
            n_random_starts = CONCAVE_RANDOM_STARTS if self.concave else DC_RANDOM_STARTS
        if n_random_starts:
            rng = np.random.default_rng(RANDOM_START_SEED)
            mus = rng.dirichlet(np.ones(mdp.n_actions), size=(n_random_starts, mdp.n_states))
            for k, pi in enumerate(occupation_from_policy(mdp.P, mus)):
                self._starts[f"random-{k}"] = pi.ravel()

    def _check_states_always_visited(self) -> None:
        """With zeros in P, a state may be left unvisited (pi_X(j) = 0, log det -> -inf)."""
        A, rhs = self.poly.equality(drop_redundant=False)
        for j in range(self.mdp.n_states):
            res = linprog(self.poly.S[j], A_eq=A, b_eq=rhs, bounds=(0, None), method="highs")
            if res.status == 0 and res.fun <= 1e-12:
                raise ValueError(
                    f"P has zero entries and state {j} can be left unvisited (min pi_X({j}) = "
                    f"{res.fun:.3g}): the Fisher form {self.form!r} needs pi_X > 0; use a P "
                    "with positive entries (e.g. a Dirichlet-smoothed estimate)"
                )

    # -- helpers ---------------------------------------------------------------------------
    def _result(self, x, run, *, budget, gamma, start, solver, edge_moves=None) -> MaskingResult:
        X, U = self.mdp.n_states, self.mdp.n_actions
        x = np.clip(np.asarray(x, dtype=float), 0.0, None)
        x = x / x.sum()
        pi = x.reshape(X, U)
        cost = float(self.poly.c @ x)
        delta = cost - self.cost0
        L = self.dc.value(x, X)
        gL = self.dc.grad(x, X)
        if budget is None and gamma == 0.0:  # no budget: min L over the polytope
            bc, grad, objective = None, gL, L
        elif budget is None:
            bc = None
            grad = 2.0 * delta * self.poly.c + gamma * gL
            objective = delta**2 + gamma * L
        else:
            bc = (1.0 + budget) * self.cost0
            grad = gL
            objective = L
        res, lam = kkt_residual(
            self.poly,
            x,
            grad,
            budget_cost=bc,
            pi_min=self.pi_min,
            bvls_always=not self._structured,
            barrier=self._structured and self.dc.b < 0 and self.pi_min == 0.0,
        )
        active = bc is not None and cost >= bc * (1 - ACTIVE_TOL)
        if budget is not None:
            gamma = 2.0 * delta / lam if lam > 0 else np.inf
            multiplier = lam
        elif gamma == 0.0:
            multiplier = 0.0
        else:
            multiplier = np.nan
        gap = float(np.max(np.abs(self.poly.E @ x)))
        excess = 0.0 if bc is None else max(0.0, cost / bc - 1.0)
        converged = bool(run.converged and res <= KKT_TOL and gap <= 1e-8 and excess <= 1e-8)
        status = run.status if run.converged else f"not converged: {run.status}"
        if run.converged and not converged:
            status = (
                f"not converged: KKT residual {res:.3g} (tol {KKT_TOL:g}), balance gap "
                f"{gap:.3g}, budget excess {excess:.3g} (tol 1e-8)"
            )
        with np.errstate(invalid="ignore", divide="ignore"):
            policy = np.where(pi.sum(1, keepdims=True) > 0, pi / pi.sum(1, keepdims=True), 1 / U)
        extra = {} if edge_moves is None else {"edge_moves": int(edge_moves)}
        return MaskingResult(
            pi=pi,
            policy=policy,
            objective=float(objective),
            logdet=float(L),
            logdet_forms=logdet_table(pi, self.mdp.P, omit_undefined=True),
            cost=cost,
            cost_perturbation=delta / self.cost0,
            budget=budget,
            budget_active=bool(active),
            multiplier=float(multiplier),
            gamma=float(gamma),
            kkt_residual=res,
            status=status,
            converged=converged,
            iterations=run.iterations,
            solver=solver,
            start=start,
            form=self.form,
            block=self.block,
            pi_min=self.pi_min,
            floor_binds=bool(self.pi_min > 0 and np.any(x <= self.pi_min * (1 + 1e-6))),
            extra=extra,
        )

    def _ccp_then_newton(self, solver, x0, budget_cost, gamma, max_iter):
        """One start: :func:`control.masking.polish.ccp_then_polish`. Returns (CCPRun, x)."""
        return ccp_then_polish(
            solver,
            x0,
            budget_cost,
            gamma,
            max_iter,
            cost0=self.cost0,
            structured=self._structured,
        )

    def _starts_with(
        self,
        warm: np.ndarray | None,
        names: tuple[str, ...] | None = None,
        budget: float | None = None,
    ) -> dict[str, np.ndarray]:
        starts = dict(self._starts)
        known = [*starts, "paper"] if self._paper_start_possible(budget) else list(starts)
        if names is not None:
            unknown = set(names) - set(known)
            if unknown:
                raise ValueError(f"unknown starts {sorted(unknown)}; known: {known}")
            starts = {k: v for k, v in starts.items() if k in names}
        if "paper" in known and (names is None or "paper" in names):
            starts["paper"] = self._paper_start(budget)
        if warm is not None:
            starts = {"warm": np.asarray(warm, dtype=float).ravel(), **starts}
        return starts

    def _paper_start_possible(self, budget: float | None) -> bool:
        return budget is not None and not self.concave and self.pi_min == 0.0

    def _paper_start(self, budget: float) -> np.ndarray:
        """The "paper" start: the minimiser of the concave sum_j log pi_X(j) (the paper's
        form up to scale) at the same budget (capped at its own b_max), found by CCP + edge
        search from its usual starts when X*U <= PAPER_START_FULL_N, else from "pi0" and
        "uniform" only (a seed for a basin, kept cheap for large models). Its basin is often
        the exact form's best."""
        if self._paper_problem is None:
            self._paper_problem = MaskingProblem(
                self.mdp,
                self.pi0,
                coefficients=(1.0, 0.0),
                solver=self.solver,
                n_random_starts=CONCAVE_RANDOM_STARTS if self.poly.n <= PAPER_START_FULL_N else 0,
            )
        pp = self._paper_problem
        if budget >= pp.b_max or not pp.b_max > 1e-12:
            # the concave problem's budget is inactive (or its minimiser is pi0 itself,
            # b_max ~ 0): its unconstrained minimiser is the seed
            return pp.unconstrained.pi.ravel()
        return pp.solve_budget(budget).pi.ravel()

    def _best_budget(self, budget_cost, warm, budget, max_iter, names=None) -> MaskingResult:
        best, best_key = None, None
        for name, x0 in self._starts_with(warm, names, budget).items():
            run, x = self._ccp_then_newton(self._budget_solver, x0, budget_cost, None, max_iter)
            moves = None
            if self.concave:
                edge = edge_search(
                    self.mdp, self.dc, run.x, budget_cost=budget_cost, rank_one=self._structured
                )
                # the edge point is exact; the LP's vertex is only as exact as Clarabel
                ev = self.dc.value(edge.x, self.mdp.n_states)
                if ev <= run.objective + 1e-9 * max(1.0, abs(run.objective)):
                    x, moves = edge.x, edge.moves
            res = self._result(
                x, run, budget=budget, gamma=None, start=name, solver="ccp", edge_moves=moves
            )
            key = (not res.converged, res.objective)
            if best is None or key < best_key:
                best, best_key = res, key
        return best

    # -- public -----------------------------------------------------------------------------
    @cached_property
    def unconstrained(self) -> MaskingResult:
        """The minimiser of L over the whole polytope (no budget), by the same solver."""
        best, best_key = None, None
        for name, x0 in self._starts.items():
            run, x = self._ccp_then_newton(self._budget_solver, x0, None, None, 300)
            if self.concave:
                x = edge_search(
                    self.mdp, self.dc, run.x, budget_cost=None, rank_one=self._structured
                ).x
            res = self._result(x, run, budget=None, gamma=0.0, start=name, solver="ccp")
            key = (not res.converged, res.logdet)
            if best is None or key < best_key:
                best, best_key = res, key
        return best

    @property
    def b_max(self) -> float:
        """Largest budget that still lowers L: the cost perturbation of :attr:`unconstrained`."""
        return self.unconstrained.cost_perturbation

    def check_budget(self, budget: float) -> float:
        budget = float(budget)
        if not (np.isfinite(budget) and budget > 0):
            raise ValueError(f"budget b = {budget!r} must be > 0 (a relative cost increase)")
        b_max = self.b_max
        if budget > b_max * (1 + 1e-9):
            raise ValueError(
                f"budget b = {budget:.6g} exceeds b_max = {b_max:.6g}, the cost perturbation "
                f"of the unconstrained minimiser of log det F (form {self.form!r}): a larger "
                "budget does not lower log det F any further"
            )
        return min(budget, b_max)

    def solve_budget(
        self,
        budget: float,
        *,
        warm_start: np.ndarray | None = None,
        starts: tuple[str, ...] | None = None,
        max_iter: int = 300,
    ) -> MaskingResult:
        """min L s.t. c0 . pi <= (1 + budget) c0 . pi0, budget in (0, b_max].

        warm_start : (X, U) an extra start ("warm"); starts : names of the documented
        starts to try (default all: "pi0", "uniform", "random-k", and for a DC objective
        "paper", the concave problem's answer at the same budget)."""
        budget = self.check_budget(budget)
        return self._best_budget((1.0 + budget) * self.cost0, warm_start, budget, max_iter, starts)

    def solve_gamma(
        self, gamma: float, *, warm_start: np.ndarray | None = None, max_iter: int = 300
    ) -> MaskingResult:
        """eq:ECCMLog1: min (c0 . (pi - pi0))^2 + gamma L, gamma > 0."""
        gamma = float(gamma)
        if not (np.isfinite(gamma) and gamma > 0):
            raise ValueError(f"gamma = {gamma!r} must be > 0 (the weight of log det F)")
        if self._gamma_solver is None:
            self._gamma_solver = CCPSolver(
                self.poly, self.dc, cost0=self.cost0, mode="gamma", pi_min=self.pi_min
            )
        best, best_key = None, None
        for name, x0 in self._starts_with(warm_start).items():
            run, x = self._ccp_then_newton(self._gamma_solver, x0, None, gamma, max_iter)
            if self.concave:  # the minimiser lies on an edge: search the edges around x
                edge = edge_search_gamma(self.mdp, self.dc, x, gamma=gamma, cost0=self.cost0)
                f_run = self._gamma_solver.objective(x, gamma)
                if self._gamma_solver.objective(edge.x, gamma) <= f_run + 1e-9 * max(
                    1.0, abs(f_run)
                ):
                    x = edge.x
                    run = replace(run, converged=True, status="converged (CCP + edges)")
            res = self._result(x, run, budget=None, gamma=gamma, start=name, solver="ccp")
            key = (not res.converged, res.objective)
            if best is None or key < best_key:
                best, best_key = res, key
        return best

    def front(
        self, budgets: np.ndarray, *, starts: tuple[str, ...] | None = None
    ) -> list[MaskingResult]:
        """The trade-off front at ``budgets`` (returned sorted ascending), in two warm-started
        passes: up the budgets (each point from its predecessor, plus ``starts``), then down
        (each point from its successor's answer alone), keeping the better answer per point,
        so a better basin found anywhere propagates along the front. ``starts`` default for
        a DC objective: every documented start at every point in the Newton route; ("pi0",)
        plus "paper" at every FRONT_PAPER_EVERY-th point in the Clarabel route; all
        documented starts for a concave one. Every point carries its KKT check."""
        default = starts is None and not self.concave
        if default:
            # the Newton route's starts are cheap: every documented one at every point (with
            # "pi0" alone and "paper" at every 5th, the 10x4 and 50x4 fronts were up to
            # 0.26 % worse than the Clarabel route's at some points); Clarabel: "pi0" alone
            starts = tuple(self._starts) if self._structured else ("pi0",)
        bs = np.sort(np.asarray(budgets, dtype=float))
        out, warm = [], None
        for k, b in enumerate(bs):
            these = starts
            every = 1 if self._structured else FRONT_PAPER_EVERY
            if default and self._paper_start_possible(b) and k % every == 0:
                these = (*starts, "paper")
            res = self.solve_budget(b, warm_start=warm, starts=these)
            out.append(res)
            warm = res.pi
        for k in range(len(bs) - 2, -1, -1):
            res = self.solve_budget(bs[k], warm_start=out[k + 1].pi, starts=())
            if (not res.converged, res.objective) < (not out[k].converged, out[k].objective):
                out[k] = res
        return out


def mask_budget(mdp: MDP, pi0: np.ndarray, budget: float, **problem) -> MaskingResult:
    """Masked plan at cost budget ``budget`` (e.g. 0.2 = 20 % more cost); ``problem`` are
    :class:`MaskingProblem` keywords (form, block, coefficients, scale, pi_min)."""
    return MaskingProblem(mdp, pi0, **problem).solve_budget(budget)


def mask_gamma(mdp: MDP, pi0: np.ndarray, gamma: float, **problem) -> MaskingResult:
    """Masked plan of eq:ECCMLog1 at weight ``gamma`` (library scaling gamma * L)."""
    return MaskingProblem(mdp, pi0, **problem).solve_gamma(gamma)


def masking_front(
    mdp: MDP,
    pi0: np.ndarray,
    *,
    n_points: int = 30,
    budgets: np.ndarray | None = None,
    **problem,
) -> list[MaskingResult]:
    """log det F against budget: ``budgets`` or ``n_points`` budgets spread geometrically over
    [b_max/100, b_max], warm-started."""
    prob = MaskingProblem(mdp, pi0, **problem)
    if budgets is None:
        budgets = prob.b_max * np.geomspace(1e-2, 1.0, n_points)
    return prob.front(budgets)
