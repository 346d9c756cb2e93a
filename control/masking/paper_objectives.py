r"""The three masking objectives, as printed in the paper and in the library's scaling.

The paper's Sec. "Minimizing Fisher Information to Mask Sensing Plan" writes each masking
problem with its own Fisher term (DESIGN §5, "note the scales"):

* eq:ECCMLog1      (c0 . (pi - pi0))^2 + gamma * log prod_i pi_X(i)
* eq:ECCMLogCost   (sum c pi - c0 . pi0)^2 + gamma1 sum (c - c0)^2
                   + gamma2 * log prod_i pi_X(i)
* eq:ECCMLogTransition
                   (c0 . (pi - pi0))^2 + gamma1 sum_u ||vec P(u)^T - vec P0(u)^T||_1
                   + gamma2 * log( prod_i pi_X(i)^{|X||U|} / prod_{i,j,u} P_ij(u) )

(the first term of eq:ECCMLogCost as printed is (sum c pi - c0 pi0)^2: the sum covers both
products). None of these Fisher terms is the log det of eq:detFIM1, which is
|X||U|^2 sum log pi_X - |U| sum log P; eq:ECCMLog1 weights sum log pi_X alone (160 times
less than eq:detFIM1 for 10 states and 4 actions) and eq:ECCMLogTransition uses the
exponents |X||U| and 1. The library replaces each Fisher term by gamma * log det F(form) of
:mod:`control.fisher` (exact form by default).

Both scalings are one :class:`FisherTerm`: coefficients on the three sums

    T(pi, P) = a sum_j log pi_X(j) + b sum_{i,u} log pi(i,u) + p sum_{i,j,u} log P_ij(u),

from :func:`literal_term` (the paper's, per equation) or :func:`library_term` (a form of
:mod:`control.fisher`, whose log det it equals exactly, kappa included). The functions
:func:`eccm_log1`, :func:`eccm_log_cost`, :func:`eccm_log_transition` evaluate an objective
with a given term and return its parts (:class:`ObjectiveValue`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import fisher

#: Equations with a paper-literal Fisher term.
EQUATIONS: tuple[str, ...] = ("ECCMLog1", "ECCMLogCost", "ECCMLogTransition")
#: The forms of :data:`control.fisher.FORMS` that make a well-posed masking objective.
MASKING_FORMS: tuple[str, ...] = ("exact", "paper", "structured_mu")
#: Names accepted by :func:`fisher_term`: those forms (or their older spellings, see
#: :func:`control.fisher.canonical_form`), and "literal".
TERM_NAMES: tuple[str, ...] = (*MASKING_FORMS, "literal")


@dataclass(frozen=True)
class FisherTerm:
    """T(pi, P) = a sum_j log pi_X(j) + b sum log pi(i,u) + p sum log P_ij(u).

    name : where the coefficients come from ("literal:ECCMLog1", "exact", ...).
    """

    a: float
    b: float
    p: float
    name: str

    def __post_init__(self) -> None:
        for field_name in ("a", "b", "p"):
            v = getattr(self, field_name)
            if not np.isfinite(v):
                raise ValueError(f"FisherTerm: {field_name} = {v!r} must be finite")

    def value(self, pi: np.ndarray, P: np.ndarray | None = None) -> float:
        """T at pi (X, U) and P (U, X, X) (P may be None when p = 0). +-inf at a zero
        argument of a log with a nonzero coefficient (the limit of the closed form)."""
        pi = np.asarray(pi, dtype=float)
        with np.errstate(divide="ignore"):
            out = 0.0
            if self.a != 0.0:
                out += self.a * float(np.sum(np.log(np.clip(pi.sum(axis=1), 0.0, None))))
            if self.b != 0.0:
                out += self.b * float(np.sum(np.log(np.clip(pi, 0.0, None))))
            if self.p != 0.0:
                if P is None:
                    raise ValueError(f"FisherTerm {self.name!r} has p = {self.p} and needs P")
                out += self.p * float(np.sum(np.log(np.clip(P, 0.0, None))))
        return float(out)


def literal_term(equation: str, n_states: int, n_actions: int) -> FisherTerm:
    """The Fisher term of ``equation`` exactly as printed (module doc).

    ECCMLog1 and ECCMLogCost: log prod_i pi_X(i) -> (a, b, p) = (1, 0, 0).
    ECCMLogTransition: log(prod_i pi_X(i)^{|X||U|} / prod P) -> (|X||U|, 0, -1).
    """
    if equation not in EQUATIONS:
        raise ValueError(f"unknown equation {equation!r}; expected one of {EQUATIONS}")
    if equation == "ECCMLogTransition":
        return FisherTerm(float(n_states * n_actions), 0.0, -1.0, f"literal:{equation}")
    return FisherTerm(1.0, 0.0, 0.0, f"literal:{equation}")


def library_term(form: str, n_states: int, n_actions: int) -> FisherTerm:
    """log det F of :mod:`control.fisher` as a :class:`FisherTerm` (its kappa(P) is the
    p sum log P part), by registry name (:data:`control.fisher.FORMS`): "exact"
    (|X||U|^2, -1, -|U|), "paper" = eq:detFIM1 (|X||U|^2, 0, -|U|), "structured_mu"
    (2|U| - 1, -1, 0). "structured_p" and "structured_both" (b > 0) are not offered: their
    masking minimiser is the unmasked plan (DESIGN §5)."""
    X, U = n_states, n_actions
    name = fisher.canonical_form(form)
    if name == "exact":
        return FisherTerm(float(X * U * U), -1.0, -float(U), name)
    if name == "paper":
        return FisherTerm(float(X * U * U), 0.0, -float(U), name)
    if name == "structured_mu":
        return FisherTerm(2.0 * U - 1.0, -1.0, 0.0, name)
    raise ValueError(
        f"Fisher form {form!r} is ill-posed for a masking objective (its minimiser is the "
        f"unmasked plan); expected one of {MASKING_FORMS}"
    )


def fisher_term(name: str, equation: str, n_states: int, n_actions: int) -> FisherTerm:
    """``name`` "literal": :func:`literal_term` of ``equation``; else :func:`library_term`."""
    if name == "literal":
        return literal_term(equation, n_states, n_actions)
    return library_term(name, n_states, n_actions)


def library_check(term: FisherTerm, pi: np.ndarray, P: np.ndarray) -> float:
    """log det F of ``term``'s form computed by :func:`control.fisher.logdet` (for checks)."""
    form, block = fisher.FORMS[term.name]
    return fisher.logdet(pi, P, form, block, check=False)


@dataclass(frozen=True)
class ObjectiveValue:
    """One objective's value and parts.

    total : the objective. cost_term : its first (squared cost) term.
    penalty_term : gamma1 times the perturbation penalty (0 for eq:ECCMLog1).
    fisher : T(pi, P) before its weight; weighted_fisher : gamma (or gamma2) * T.
    term : the FisherTerm's name.
    """

    total: float
    cost_term: float
    penalty_term: float
    fisher: float
    weighted_fisher: float
    term: str

    def to_dict(self) -> dict:
        return {
            "total": self.total,
            "cost_term": self.cost_term,
            "penalty_term": self.penalty_term,
            "fisher": self.fisher,
            "weighted_fisher": self.weighted_fisher,
            "term": self.term,
        }


def _value(cost_term: float, penalty: float, gamma: float, term: FisherTerm, T: float):
    w = gamma * T if gamma != 0.0 else 0.0
    return ObjectiveValue(
        float(cost_term + penalty + w),
        float(cost_term),
        float(penalty),
        float(T),
        float(w),
        term.name,
    )


def _check_gamma(name: str, g: float) -> float:
    g = float(g)
    if not (np.isfinite(g) and g >= 0):
        raise ValueError(f"{name} = {g!r} must be finite and >= 0")
    return g


def eccm_log1(
    pi: np.ndarray,
    *,
    c0: np.ndarray,
    pi0: np.ndarray,
    P: np.ndarray,
    gamma: float,
    term: FisherTerm,
) -> ObjectiveValue:
    """eq:ECCMLog1: (sum c0 (pi - pi0))^2 + gamma T(pi, P). Arrays (X, U), P (U, X, X)."""
    gamma = _check_gamma("gamma", gamma)
    d = float(np.sum(np.asarray(c0) * (np.asarray(pi) - np.asarray(pi0))))
    return _value(d * d, 0.0, gamma, term, term.value(pi, P))


def eccm_log_cost(
    pi: np.ndarray,
    c: np.ndarray,
    *,
    c0: np.ndarray,
    pi0: np.ndarray,
    P: np.ndarray,
    gamma1: float,
    gamma2: float,
    term: FisherTerm,
) -> ObjectiveValue:
    """eq:ECCMLogCost: (sum c pi - sum c0 pi0)^2 + gamma1 sum (c - c0)^2 + gamma2 T(pi, P).

    pi, c, c0, pi0 : (X, U); P : (U, X, X) (used by T only when term.p != 0).
    """
    gamma1, gamma2 = _check_gamma("gamma1", gamma1), _check_gamma("gamma2", gamma2)
    c, c0 = np.asarray(c, dtype=float), np.asarray(c0, dtype=float)
    d = float(np.sum(c * pi) - np.sum(c0 * pi0))
    pen = gamma1 * float(np.sum((c - c0) ** 2))
    return _value(d * d, pen, gamma2, term, term.value(pi, P))


def transition_perturbation(P: np.ndarray, P0: np.ndarray) -> float:
    """sum_u ||vec P(u)^T - vec P0(u)^T||_1 = sum over all entries |P - P0| (the paper's
    plotted l1 sum; the total variation of a row is half its l1 distance)."""
    return float(np.sum(np.abs(np.asarray(P, dtype=float) - np.asarray(P0, dtype=float))))


def eccm_log_transition(
    pi: np.ndarray,
    P: np.ndarray,
    *,
    c0: np.ndarray,
    pi0: np.ndarray,
    P0: np.ndarray,
    gamma1: float,
    gamma2: float,
    term: FisherTerm,
) -> ObjectiveValue:
    """eq:ECCMLogTransition: (sum c0 (pi - pi0))^2 + gamma1 sum_u ||P(u) - P0(u)||_1
    + gamma2 T(pi, P). pi, c0, pi0 : (X, U); P, P0 : (U, X, X)."""
    gamma1, gamma2 = _check_gamma("gamma1", gamma1), _check_gamma("gamma2", gamma2)
    d = float(np.sum(np.asarray(c0) * (np.asarray(pi) - np.asarray(pi0))))
    pen = gamma1 * transition_perturbation(P, P0)
    return _value(d * d, pen, gamma2, term, term.value(pi, P))
