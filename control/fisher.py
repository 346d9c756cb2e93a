r"""Fisher information of the adversary who watches the state-action chain (DESIGN §5).

The adversary observes y_k = (x_k, u_k), a Markov chain on M = |X||U| states with
(eq:AugTrans)

    A[(i,u),(j,u')] = mu(u'|j) P_ij(u),        index m = i*|U| + u  (pi.ravel() order)

and stationary law pi(i,u) (when pi satisfies the balance constraints of eq:LPPrim).

Every closed form below is, as a function of pi with P fixed,

    log det F = a * sum_j log pi_X(j) + b * sum_{i,u} log pi(i,u) + kappa(P)

with coefficients (a, b, kappa) per form (see :func:`logdet_coefficients`):

=============================  ============  ===========  ======================
form / block                   a             b            kappa(P)
=============================  ============  ===========  ======================
exact (free entries of A)      |X||U|^2      -1           -|U| sum log P
paper (eq:detFIM1)             |X||U|^2       0           -|U| sum log P
structured, block "policy"     2|U| - 1      -1            0
structured, block "transition" 0             |X| - 1      -sum log P
structured, block "both"       2|U| - 1      |X| - 2      -sum log P
=============================  ============  ===========  ======================

* exact: F is block diagonal over m with blocks pi_m (diag(1/A_mn) + 11^T/A_mM), so
  log det F = sum_m [(M-1) log pi_m - sum_n log A_mn].
* paper: eq:detFIM puts the exponent M (not M-1) on pi_m; the result differs from the exact
  form by exactly sum log pi(i,u). It is not the determinant of any FIM.
* structured theta = (mu, P): the mu block is sum_j [(|U|-1) log pi_X(j) - sum_u log mu(u|j)],
  the P block sum_{i,u} [(|X|-1) log pi(i,u) - sum_j log P_ij(u)].

Deterministic plans (some pi(i,u) = 0) are handled explicitly, never as NaN: the value is
the limit of the closed form along any path of interior plans, i.e. sign(-b) * inf. So the
exact form and the policy block are +inf (the adversary learns a deterministic plan
exactly), the transition block is -inf (rows of unused actions carry no information), the
"both" block is -inf for |X| >= 3 (b = |X| - 2 > 0; finite for |X| = 2, where the two
blocks' divergences cancel), and the paper's form stays finite. pi_X(j) > 0 for every j
whenever P > 0 and pi is in the occupation polytope.

The FIM matrices themselves (:func:`fim`) are built for interior plans only (every
parameter strictly inside its simplex); at a deterministic plan the parameters on the
boundary have infinite information and the unused rows of P zero information, and
:func:`fim` raises a ValueError that says so instead of returning inf/NaN entries.

The forms by name (:data:`FORMS`, the names of scenario files, the CLI, summaries, replay
and studies): "exact", "paper", "structured_both", "structured_mu" (the policy block) and
"structured_p" (the transition block); :func:`canonical_form` also reads the older spellings
and :func:`logdet_table` gives log det F in every form.

Parameter order of :func:`fim`:

* params="A": the M(M-1) free entries a_mn = A[m, n], n = 0..M-2 (the last column is
  1 - sum of the others), index m*(M-1) + n.
* params="structured": first mu(u|j) for u = 0..U-2 (index j*(U-1) + u), then
  P_ij(u) for j = 0..X-2 (index X(U-1) + (i*U + u)*(X-1) + j).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Form = Literal["exact", "paper", "structured"]
Block = Literal["both", "policy", "transition"]
Params = Literal["A", "structured"]

BASE_FORMS: tuple[str, ...] = ("exact", "paper", "structured")
BLOCKS: tuple[str, ...] = ("both", "policy", "transition")
PARAMS: tuple[str, ...] = ("A", "structured")

#: The registry of Fisher forms: name (as in scenario files, the CLI, summaries, replay and
#: studies) -> (form, block) of :func:`logdet`.
FORMS: dict[str, tuple[str, str]] = {
    "exact": ("exact", "both"),
    "paper": ("paper", "both"),
    "structured_both": ("structured", "both"),
    "structured_mu": ("structured", "policy"),
    "structured_p": ("structured", "transition"),
}
#: Older spellings of the registry names, read by :func:`canonical_form`.
FORM_ALIASES: dict[str, str] = {
    "policy": "structured_mu",
    "structured-policy": "structured_mu",
    "transition": "structured_p",
    "structured-transition": "structured_p",
    "both": "structured_both",
    "structured-both": "structured_both",
}

#: Tolerance on sum(pi) = 1 and on the balance constraints when logdet(check=True).
BALANCE_TOL = 1e-6


@dataclass(frozen=True)
class LogdetCoefficients:
    """log det F(pi) = a * sum_j log pi_X(j) + b * sum log pi(i,u) + kappa (P fixed)."""

    a: float
    b: float
    kappa: float


@dataclass(frozen=True)
class AugmentedChain:
    """The adversary's chain (eq:AugTrans).

    A : (M, M) with M = X*U, row m = i*U + u, column n = j*U + u'.
    stationary : (M,) stationary law of A (computed from A, not copied from pi).
    policy : (X, U) mu(u|j) = pi(j,u) / pi_X(j).
    """

    A: np.ndarray
    stationary: np.ndarray
    policy: np.ndarray


def canonical_form(name: str) -> str:
    """The registry name (a key of :data:`FORMS`) of ``name``, which is a registry name or
    one of its older spellings (:data:`FORM_ALIASES`, e.g. "structured-policy" ->
    "structured_mu"). Raises ValueError naming the bad value and the allowed names."""
    if name in FORMS:
        return name
    if name in FORM_ALIASES:
        return FORM_ALIASES[name]
    raise ValueError(
        f"unknown Fisher form {name!r}; expected one of {list(FORMS)} "
        f"(older spellings: {list(FORM_ALIASES)})"
    )


def _check_form(form: str, block: str) -> None:
    if form not in BASE_FORMS:
        raise ValueError(f"unknown Fisher form {form!r}; expected one of {BASE_FORMS}")
    if block not in BLOCKS:
        raise ValueError(f"unknown Fisher block {block!r}; expected one of {BLOCKS}")


def _as_pi_P(pi: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # C-contiguous copies: sums over strided views can differ in the last bit, and a
    # replayed run must reproduce log det F to the bit whatever P's memory layout.
    pi = np.ascontiguousarray(pi, dtype=float)
    P = np.ascontiguousarray(P, dtype=float)
    if P.ndim != 3 or P.shape[1] != P.shape[2]:
        raise ValueError(f"P must have shape (U, X, X), got {P.shape}")
    if pi.shape != (P.shape[1], P.shape[0]):
        raise ValueError(f"pi must have shape (X, U) = {(P.shape[1], P.shape[0])}, got {pi.shape}")
    return pi, P


def _require_positive_P(P: np.ndarray, form: str, block: str) -> None:
    if np.any(P <= 0):
        u, i, j = (int(k) for k in np.argwhere(P <= 0)[0])
        raise ValueError(
            f"Fisher form {form!r} (block {block!r}) needs every P_ij(u) > 0: "
            f"P[{u}, {i}, {j}] = {float(P[u, i, j])!r} (the FIM has log P terms)"
        )


def needs_positive_P(form: str, block: str = "both") -> bool:
    """Whether log det F(form, block) has log P terms (every form but the structured policy
    block), so that it is defined only for P > 0."""
    _check_form(form, block)
    return not (form == "structured" and block == "policy")


def logdet_coefficients(
    P: np.ndarray, form: Form = "exact", block: Block = "both"
) -> LogdetCoefficients:
    """Coefficients (a, b, kappa) of log det F as a function of pi (table in the module doc).

    ``block`` applies to ``form="structured"`` only. Raises ValueError when the form needs
    P > 0 and P has a zero entry.
    """
    _check_form(form, block)
    P = np.asarray(P, dtype=float)
    n_actions, n_states, _ = P.shape
    if not needs_positive_P(form, block):
        return LogdetCoefficients(2 * n_actions - 1, -1.0, 0.0)
    _require_positive_P(P, form, block)
    sum_log_P = float(np.sum(np.log(P)))
    if form == "exact":
        return LogdetCoefficients(n_states * n_actions**2, -1.0, -n_actions * sum_log_P)
    if form == "paper":
        return LogdetCoefficients(n_states * n_actions**2, 0.0, -n_actions * sum_log_P)
    if block == "transition":
        return LogdetCoefficients(0.0, n_states - 1.0, -sum_log_P)
    return LogdetCoefficients(2 * n_actions - 1.0, n_states - 2.0, -sum_log_P)


def _check_polytope(pi: np.ndarray, P: np.ndarray) -> None:
    if np.any(pi < -BALANCE_TOL):
        i, u = (int(k) for k in np.argwhere(pi < -BALANCE_TOL)[0])
        raise ValueError(f"pi[{i}, {u}] = {float(pi[i, u])!r} is negative")
    total = pi.sum()
    if abs(total - 1.0) > BALANCE_TOL:
        raise ValueError(f"pi sums to {float(total)!r}, not 1 (tolerance {BALANCE_TOL:g})")
    inflow = np.einsum("uij,iu->j", P, pi)
    gap = np.abs(pi.sum(axis=1) - inflow)
    if np.any(gap > BALANCE_TOL):
        j = int(np.argmax(gap))
        raise ValueError(
            f"pi is not stationary for P: balance of state {j} is off by {gap[j]:.3g} "
            f"(tolerance {BALANCE_TOL:g}); the closed forms assume pi is A's stationary law"
        )


def logdet(
    pi: np.ndarray,
    P: np.ndarray,
    form: Form = "exact",
    block: Block = "both",
    *,
    check: bool = True,
) -> float:
    """log det of the adversary's per-sample FIM, in closed form.

    pi : (X, U) occupation measure (eq:LPPrim), stationary for P.
    P : (U, X, X) conditional transition tensor.
    form : "exact" (free entries of A; default), "paper" (eq:detFIM1, named as the paper's),
        or "structured" (theta = (mu, P)) with ``block`` "both", "policy" or "transition".
    check : verify that pi lies in the occupation polytope of P (tolerance BALANCE_TOL).

    Returns a float; +inf or -inf for deterministic plans as the module doc says.
    """
    pi, P = _as_pi_P(pi, P)
    coef = logdet_coefficients(P, form, block)
    if check:
        _check_polytope(pi, P)
    pi_x = pi.sum(axis=1)
    if np.any(pi_x <= 0):
        raise ValueError(
            f"state {int(np.argmin(pi_x))} has pi_X = {float(pi_x.min())!r}: an unvisited state "
            "has no Fisher information (P must be positive for pi_X > 0)"
        )
    value = coef.a * float(np.sum(np.log(pi_x))) + coef.kappa
    if coef.b != 0.0:
        if np.any(pi <= 0):
            return float(np.sign(-coef.b) * np.inf)
        value += coef.b * float(np.sum(np.log(pi)))
    return value


def logdet_table(
    pi: np.ndarray, P: np.ndarray, *, omit_undefined: bool = False
) -> dict[str, float]:
    """log det F of plan pi (X, U) under P (U, X, X) in every form of :data:`FORMS`.

    pi is clipped at 0 (a solver's -1e-17 is a zero) and not checked against the polytope
    (``check=False``). Values are plain floats, +-inf where the form diverges (module doc).
    omit_undefined : when P has a zero entry, leave out the forms that need P > 0
        (:func:`needs_positive_P`) instead of raising ValueError.
    """
    pi = np.clip(np.asarray(pi, dtype=float), 0.0, None)
    skip = omit_undefined and bool(np.any(np.asarray(P) <= 0))
    return {
        name: float(logdet(pi, P, form, block, check=False))
        for name, (form, block) in FORMS.items()
        if not (skip and needs_positive_P(form, block))
    }


def logdet_grad(
    pi: np.ndarray, P: np.ndarray, form: Form = "exact", block: Block = "both"
) -> np.ndarray:
    """Gradient of :func:`logdet` with respect to pi (X, U), P fixed.

    pi, P, form, block : as in :func:`logdet` (no polytope check here).
    d/dpi(i,u) = a / pi_X(i) + b / pi(i,u). Entries where pi(i,u) <= 0 and b != 0 are
    sign(b) * inf (the limit of b / pi(i,u) as pi(i,u) -> 0+).
    """
    pi, P = _as_pi_P(pi, P)
    coef = logdet_coefficients(P, form, block)
    pi_x = pi.sum(axis=1, keepdims=True)
    grad = np.broadcast_to(coef.a / pi_x, pi.shape).copy()
    if coef.b != 0.0:
        with np.errstate(divide="ignore"):
            grad += np.where(pi > 0, coef.b / np.where(pi > 0, pi, 1.0), np.sign(coef.b) * np.inf)
    return grad


def policy_from_occupation(pi: np.ndarray) -> np.ndarray:
    """mu(u|i) = pi(i,u) / sum_u pi(i,u) (X, U); a state with no mass gets the uniform policy."""
    pi = np.asarray(pi, dtype=float)
    pi_x = pi.sum(axis=1, keepdims=True)
    uniform = np.full_like(pi, 1.0 / pi.shape[1])
    return np.where(pi_x > 0, pi / np.where(pi_x > 0, pi_x, 1.0), uniform)


def stationary_distribution(A: np.ndarray) -> np.ndarray:
    """Stationary law of a unichain stochastic matrix A (M, M): solve pi (I - A) = 0, sum 1.

    Solved as a least-squares system with the normalisation appended, so it works for chains
    with transient states (their mass is 0 up to rounding).
    """
    A = np.asarray(A, dtype=float)
    M = A.shape[0]
    lhs = np.vstack([(np.eye(M) - A).T, np.ones((1, M))])
    rhs = np.zeros(M + 1)
    rhs[-1] = 1.0
    law, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    law = np.clip(law, 0.0, None)
    return law / law.sum()


def augmented_chain(pi: np.ndarray, P: np.ndarray) -> AugmentedChain:
    """The state-action chain A (eq:AugTrans) of plan pi (X, U) and transitions P (U, X, X).

    A[(i,u),(j,u')] = mu(u'|j) P_ij(u) with m = i*U + u; its stationary law is computed from
    A itself (it equals pi.ravel() when pi is stationary for P).
    """
    pi, P = _as_pi_P(pi, P)
    mu = policy_from_occupation(pi)
    n_states, n_actions = pi.shape
    # A[i, u, j, u'] = P[u, i, j] * mu[j, u']
    A = np.einsum("uij,jv->iujv", P, mu).reshape(n_states * n_actions, n_states * n_actions)
    return AugmentedChain(A=A, stationary=stationary_distribution(A), policy=mu)


def _categorical_fim(weight: float, p: np.ndarray) -> np.ndarray:
    """FIM of ``weight`` draws of a categorical p (K,) in its K-1 free entries:
    weight (diag(1/p_n) + 11^T / p_K), n < K (Takeuchi 2009; 1/p_K, not the paper's 1/a_1n)."""
    return weight * (np.diag(1.0 / p[:-1]) + 1.0 / p[-1])


def _require_interior(name: str, values: np.ndarray) -> None:
    if np.any(values <= 0):
        idx = tuple(int(k) for k in np.argwhere(values <= 0)[0])
        raise ValueError(
            f"fim: {name}[{', '.join(map(str, idx))}] = {float(values[idx])!r} is not > 0; the FIM "
            "matrix exists only for interior plans (a deterministic plan puts parameters on "
            "the simplex boundary). Use logdet(), which returns the +-inf limit."
        )


def fim(
    pi: np.ndarray,
    P: np.ndarray,
    params: Params = "A",
    *,
    check: bool = True,
) -> np.ndarray:
    """The adversary's per-sample Fisher information matrix (parameter order: module doc).

    pi : (X, U) occupation measure, stationary for P, every entry > 0.
    P : (U, X, X), every entry > 0.
    params : "A" (the M(M-1) free entries of the chain A, eq:AugTrans; block diagonal with
        blocks pi_m (diag(1/A_mn) + 11^T/A_mM)) or "structured" (theta = (mu, P):
        X(U-1) + XU(X-1) parameters, block diagonal with mu blocks
        pi_X(j) (diag(1/mu) + 11^T/mu_U) and P blocks pi(i,u) (diag(1/P_i.(u)) + 11^T/P_iX(u))).
    check : verify that pi lies in the occupation polytope of P.

    Returns the (r, r) symmetric matrix; slogdet of it equals :func:`logdet` with
    form="exact" (params="A") or form="structured", block="both".
    """
    pi, P = _as_pi_P(pi, P)
    if params not in PARAMS:
        raise ValueError(f"unknown FIM parameterisation {params!r}; expected one of {PARAMS}")
    if check:
        _check_polytope(pi, P)
    _require_interior("pi", pi)
    _require_interior("P", P)
    n_states, n_actions = pi.shape
    if params == "A":
        chain = augmented_chain(pi, P)
        blocks = [_categorical_fim(w, row) for w, row in zip(pi.ravel(), chain.A, strict=True)]
    else:
        mu = policy_from_occupation(pi)
        pi_x = pi.sum(axis=1)
        blocks = [_categorical_fim(pi_x[j], mu[j]) for j in range(n_states)]
        blocks += [
            _categorical_fim(pi[i, u], P[u, i]) for i in range(n_states) for u in range(n_actions)
        ]
    return _block_diag(blocks)


def _block_diag(blocks: list[np.ndarray]) -> np.ndarray:
    sizes = [b.shape[0] for b in blocks]
    out = np.zeros((sum(sizes), sum(sizes)))
    start = 0
    for b, k in zip(blocks, sizes, strict=True):
        out[start : start + k, start : start + k] = b
        start += k
    return out


def structured_jacobian(pi: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Jacobian J = d a / d theta (M(M-1), X(U-1) + XU(X-1)) of the free entries of A
    (eq:AugTrans, A[(i,u),(j,u')] = mu(u'|j) P_ij(u)) with respect to theta = (mu, P) in the
    free parameters of :func:`fim` (so that fim(params="structured") = J^T fim(params="A") J).

    pi : (X, U) plan (only mu = pi / pi_X enters); P : (U, X, X).
    """
    pi, P = _as_pi_P(pi, P)
    mu = policy_from_occupation(pi)
    n_states, n_actions = pi.shape
    M = n_states * n_actions
    # dA[i,u,j,u', theta] over the full M x M matrix, then drop the last column n = M-1.
    d_mu = np.zeros((n_states, n_actions, n_states, n_actions, n_states, n_actions - 1))
    d_P = np.zeros((n_states, n_actions, n_states, n_actions, n_states, n_actions, n_states - 1))
    for j in range(n_states):
        for v in range(n_actions - 1):
            # mu(v|j) free, mu(U-1|j) = 1 - sum_v mu(v|j)
            d_mu[:, :, j, v, j, v] = P[:, :, j].T
            d_mu[:, :, j, n_actions - 1, j, v] = -P[:, :, j].T
    for i in range(n_states):
        for u in range(n_actions):
            for k in range(n_states - 1):
                # P_ik(u) free, P_i,X-1(u) = 1 - sum_k P_ik(u)
                d_P[i, u, k, :, i, u, k] = mu[k]
                d_P[i, u, n_states - 1, :, i, u, k] = -mu[n_states - 1]
    J = np.concatenate([d_mu.reshape(M, M, -1), d_P.reshape(M, M, -1)], axis=2)  # (M, M, r_theta)
    return J[:, :-1, :].reshape(M * (M - 1), -1)
