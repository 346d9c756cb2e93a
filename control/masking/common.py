r"""Shared pieces of the masking solvers (DESIGN §5 "Masking problems").

Every masking objective is, with P fixed, a difference of convex functions of the
occupation measure pi (X, U) (flattened in ``pi.ravel()`` order, m = i*U + u):

    L(pi) = a * sum_j log pi_X(j) + b * sum_{i,u} log pi(i,u) + kappa

(:func:`control.fisher.logdet_coefficients` gives (a, b, kappa) per Fisher form). A term with
a positive coefficient is concave, one with a negative coefficient convex. The solvers take
(a, b) directly, so paper-literal scalings (eq:ECCMLog1 weights sum_j log pi_X(j) alone:
a = 1, b = 0) and later algorithms reuse them.

The occupation polytope (eq:LPPrim): pi >= 0, sum pi = 1, balance
sum_u pi(j,u) = sum_{i,u} P_ij(u) pi(i,u); as matrices E pi = 0 (X rows, one redundant) and
1^T pi = 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import fisher
from ..mdp import MDP

#: Tolerance on pi0 lying in the occupation polytope.
PI0_TOL = 1e-6


@dataclass(frozen=True)
class DC:
    """log det F(pi) = a sum_j log pi_X(j) + b sum log pi(i,u) + kappa, split for the CCP."""

    a: float
    b: float
    kappa: float = 0.0

    @property
    def concave_a(self) -> float:
        return max(self.a, 0.0)

    @property
    def concave_b(self) -> float:
        return max(self.b, 0.0)

    @property
    def convex_a(self) -> float:
        """-min(a, 0) >= 0: weight of the convex term -sum log pi_X."""
        return max(-self.a, 0.0)

    @property
    def convex_b(self) -> float:
        """-min(b, 0) >= 0: weight of the convex term -sum log pi."""
        return max(-self.b, 0.0)

    def value(self, x: np.ndarray, n_states: int) -> float:
        """L at x (X*U,); +-inf where a log argument is 0."""
        x = np.asarray(x, dtype=float)
        px = x.reshape(n_states, -1).sum(axis=1)
        with np.errstate(divide="ignore"):
            out = self.kappa
            if self.a != 0.0:
                out += self.a * float(np.sum(np.log(np.maximum(px, 0.0))))
            if self.b != 0.0:
                out += self.b * float(np.sum(np.log(np.maximum(x, 0.0))))
        return float(out) if np.isfinite(out) else out

    def grad(self, x: np.ndarray, n_states: int) -> np.ndarray:
        """dL/dx (X*U,): a / pi_X(i) + b / pi(i,u)."""
        x = np.asarray(x, dtype=float)
        n_actions = x.size // n_states
        px = x.reshape(n_states, n_actions).sum(axis=1)
        g = np.repeat(self.a / px, n_actions)
        if self.b != 0.0:
            with np.errstate(divide="ignore"):
                g = g + self.b / x
        return g

    def concave_grad(self, x: np.ndarray, n_states: int) -> np.ndarray:
        """Gradient of the concave part only (the CCP's linearisation)."""
        x = np.asarray(x, dtype=float)
        n_actions = x.size // n_states
        px = x.reshape(n_states, n_actions).sum(axis=1)
        g = np.repeat(self.concave_a / px, n_actions)
        if self.concave_b != 0.0:
            g = g + self.concave_b / x
        return g


def dc_coefficients(
    P: np.ndarray, form: str = "exact", block: str = "both", *, scale: float = 1.0
) -> DC:
    """(a, b, kappa) of ``scale * log det F(form, block)`` (validates form, block and P)."""
    coef = fisher.logdet_coefficients(P, form, block)  # raises on zero P where needed
    return DC(scale * coef.a, scale * coef.b, scale * coef.kappa)


@dataclass(frozen=True, eq=False)
class Polytope:
    """The occupation polytope of an MDP as matrices over x = pi.ravel() (X*U,).

    E : (X, X*U) balance rows, E x = 0 (row j: pi_X(j) - inflow(j)).
    c : (X*U,) cost c0.ravel().
    S : (X, X*U) state aggregation, S x = pi_X.
    """

    n_states: int
    n_actions: int
    E: np.ndarray
    c: np.ndarray
    S: np.ndarray

    @property
    def n(self) -> int:
        return self.n_states * self.n_actions

    def equality(self, *, drop_redundant: bool) -> tuple[np.ndarray, np.ndarray]:
        """(A_eq, b_eq) with rows [E; 1^T]; ``drop_redundant`` drops the last balance row."""
        E = self.E[:-1] if drop_redundant else self.E
        A = np.vstack([E, np.ones((1, self.n))])
        rhs = np.zeros(A.shape[0])
        rhs[-1] = 1.0
        return A, rhs


def polytope(mdp: MDP) -> Polytope:
    """Matrices of the occupation polytope (eq:LPPrim) of ``mdp``."""
    X, U = mdp.n_states, mdp.n_actions
    S = np.kron(np.eye(X), np.ones((1, U)))
    # inflow(j) = sum_{i,u} P[u,i,j] pi(i,u): column m = i*U + u holds P[u, i, :]
    inflow = np.transpose(mdp.P, (2, 1, 0)).reshape(X, X * U)
    return Polytope(X, U, S - inflow, np.asarray(mdp.c, dtype=float).ravel(), S)


def check_bcd_settings(
    gamma1: float, gamma2: float, tol: float, max_iter: int
) -> tuple[float, float]:
    """Validate the settings of the block coordinate descents (Algorithms 1 and 2):
    gamma1, gamma2 finite and > 0, tol > 0, max_iter >= 1. Returns (gamma1, gamma2) as
    floats."""
    gamma1, gamma2 = float(gamma1), float(gamma2)
    for name, g in (("gamma1", gamma1), ("gamma2", gamma2)):
        if not (np.isfinite(g) and g > 0):
            raise ValueError(f"{name} = {g!r} must be finite and > 0")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol = {tol!r} must be > 0")
    if int(max_iter) < 1:
        raise ValueError(f"max_iter = {max_iter!r} must be >= 1")
    return gamma1, gamma2


def check_pi0(mdp: MDP, pi0: np.ndarray) -> tuple[np.ndarray, float]:
    """Validate the unmasked plan pi0 (X, U); return (pi0, c0 . pi0). c0 . pi0 must be > 0."""
    pi0 = np.asarray(pi0, dtype=float)
    shape = (mdp.n_states, mdp.n_actions)
    if pi0.shape != shape:
        raise ValueError(f"pi0 must have shape (X, U) = {shape}, got {pi0.shape}")
    if np.any(pi0 < -PI0_TOL) or abs(pi0.sum() - 1.0) > PI0_TOL:
        raise ValueError(
            f"pi0 is not an occupation measure: min {pi0.min():.3g}, sum {pi0.sum():.12g}"
        )
    inflow = np.einsum("uij,iu->j", mdp.P, pi0)
    gap = np.max(np.abs(pi0.sum(axis=1) - inflow))
    if gap > PI0_TOL:
        raise ValueError(f"pi0 is not stationary for P: balance off by {gap:.3g}")
    cost0 = float(np.sum(mdp.c * pi0))
    if not cost0 > 0.0:
        raise ValueError(
            f"the unmasked cost c0 . pi0 = {cost0!r} must be > 0: budgets are relative to it"
        )
    return pi0, cost0


def uniform_policy_plan(mdp: MDP) -> np.ndarray:
    """Occupation measure (X, U) of the uniform policy mu(u|i) = 1/U (interior when P > 0)."""
    mu = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    return occupation_from_policy(mdp.P, mu)


def occupation_from_policy(P: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """pi(i,u) = p(i) mu(u|i), p the stationary law of P_mu = sum_u mu(u|i) P_ij(u).

    P : (U, X, X); mu : (..., X, U) rows stochastic. Returns (..., X, U). Solves
    p (I - P_mu) = 0 with one equation replaced by sum p = 1 (unichain P).
    """
    mu = np.asarray(mu, dtype=float)
    X = P.shape[1]
    P_mu = np.einsum("...iu,uij->...ij", mu, P)
    M = np.swapaxes(np.eye(X) - P_mu, -1, -2).copy()
    M[..., -1, :] = 1.0
    rhs = np.zeros(mu.shape[:-1])
    rhs[..., -1] = 1.0
    p = np.linalg.solve(M, rhs[..., None])[..., 0]
    p = np.clip(p, 0.0, None)
    p /= p.sum(axis=-1, keepdims=True)
    return p[..., None] * mu
