r"""The adversary's estimators: count MLE and Dirichlet posterior (DESIGN §6).

Everything is a function of the transition counts of the augmented chain,

    N[m, n] = #{k in 0..n-1 : y_k = m, y_{k+1} = n},   m = i*|U| + u, n = j*|U| + u',

because the log-likelihood of eq:MLE (conditional on y_0) is sum_{m,n} N[m,n] log A_mn
with A_mn = mu(u'|j) P_ij(u) (eq:AugTrans). Two parameterisations are estimated:

* free entries of A (the paper's eq:MLE): A_hat[m, n] = N[m, n] / N[m, :].sum();
* structured theta = (mu, P): the likelihood factorises, so
  P_hat_ij(u) = N_P[u, i, j] / N_P[u, i, :].sum() with N_P[u, i, j] = sum_u' N[(i,u),(j,u')],
  mu_hat(u'|j) = N_mu[j, u'] / N_mu[j, :].sum() with N_mu[j, u'] = sum_{i,u} N[(i,u),(j,u')]
  (the action u_0 of the first epoch enters no transition and is not used).

Rows that were never visited (zero count) have no MLE; the estimate stores the uniform
guess 1/K there and flags the row in ``*_row_counts == 0``. :func:`estimation_error` scores
them by a stated convention.

Bayesian estimator: independent symmetric (or given) Dirichlet priors on every row of each
parameterisation; the posterior of a row is Dirichlet(counts + alpha), its mean
(N_k + alpha_k) / (N + sum alpha) and the marginal of entry k Beta(N_k + alpha_k,
N + sum alpha - N_k - alpha_k), whose quantiles give equal-tailed credible intervals
(:func:`control.dirichlet_posterior`, the code the controller's empirical MDP uses).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from control import dirichlet_posterior

from .trajectory import Trajectory, check_labels


@dataclass(frozen=True, eq=False)
class Estimate:
    """The adversary's estimate of the augmented chain, the transitions and the plan.

    method : "mle", "bayes" or "em"
    n_states, n_actions : |X|, |U|; M = X*U
    n_transitions : number of transitions the estimate used
    transition_counts : (M, M) N[m, n] (expected counts for "em")
    A : (M, M) estimate of the free-entry augmented matrix (eq:AugTrans; "em": mu_hat P_hat)
    P : (U, X, X) estimate of P_ij(u)
    policy : (X, U) estimate of mu(u|j)
    occupation : (X, U) empirical occupation pi_hat(i,u) = N[m, :].sum() / n
    A_row_counts : (M,) visits of each row of A (also the rows of P, reshaped (X, U))
    policy_row_counts : (X,) visits of each state as the target of a transition
    intervals : {"A", "P", "policy"} -> (2, ...) lower and upper credible bounds ("bayes" only)
    credible_level : level of those intervals (e.g. 0.95), None for point estimators
    prior : Dirichlet concentrations {"A", "P", "policy"} (floats), None for the MLE
    info : extra diagnostics (EM: iterations, log-likelihood, converged)
    """

    method: str
    n_states: int
    n_actions: int
    n_transitions: int
    transition_counts: np.ndarray
    A: np.ndarray
    P: np.ndarray
    policy: np.ndarray
    occupation: np.ndarray
    A_row_counts: np.ndarray
    policy_row_counts: np.ndarray
    intervals: dict | None = None
    credible_level: float | None = None
    prior: dict | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in (
            "transition_counts",
            "A",
            "P",
            "policy",
            "occupation",
            "A_row_counts",
            "policy_row_counts",
        ):
            arr = np.array(getattr(self, name), dtype=float)  # own copy, then read-only
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        M = self.n_states * self.n_actions
        shapes = {
            "transition_counts": (M, M),
            "A": (M, M),
            "P": (self.n_actions, self.n_states, self.n_states),
            "policy": (self.n_states, self.n_actions),
            "occupation": (self.n_states, self.n_actions),
            "A_row_counts": (M,),
            "policy_row_counts": (self.n_states,),
        }
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(
                    f"Estimate.{name} must have shape {shape}, got {getattr(self, name).shape}"
                )

    @classmethod
    def from_dict(cls, d: dict) -> Estimate:
        """Inverse of :meth:`to_dict` (e.g. for an estimate read back from an MCAP log)."""
        intervals = d.get("intervals")
        return cls(
            method=d["method"],
            n_states=int(d["n_states"]),
            n_actions=int(d["n_actions"]),
            n_transitions=int(d["n_transitions"]),
            transition_counts=np.asarray(d["transition_counts"], dtype=float),
            A=np.asarray(d["A"], dtype=float),
            P=np.asarray(d["P"], dtype=float),
            policy=np.asarray(d["policy"], dtype=float),
            occupation=np.asarray(d["occupation"], dtype=float),
            A_row_counts=np.asarray(d["A_row_counts"], dtype=float),
            policy_row_counts=np.asarray(d["policy_row_counts"], dtype=float),
            intervals=None
            if intervals is None
            else {k: np.asarray(v, dtype=float) for k, v in intervals.items()},
            credible_level=d.get("credible_level"),
            prior=d.get("prior"),
            info=dict(d.get("info", {})),
        )

    @property
    def P_row_counts(self) -> np.ndarray:
        """(U, X) visits of row (i, u) of P, i.e. A_row_counts reshaped and transposed."""
        return self.A_row_counts.reshape(self.n_states, self.n_actions).T

    def to_dict(self) -> dict:
        """JSON-ready dict (lists of floats) for the MCAP topic /adversary/estimate."""
        out = {
            "method": self.method,
            "n_states": self.n_states,
            "n_actions": self.n_actions,
            "n_transitions": self.n_transitions,
            "transition_counts": self.transition_counts.tolist(),
            "A": self.A.tolist(),
            "P": self.P.tolist(),
            "policy": self.policy.tolist(),
            "occupation": self.occupation.tolist(),
            "A_row_counts": self.A_row_counts.tolist(),
            "policy_row_counts": self.policy_row_counts.tolist(),
            "n_unvisited_A_rows": int(np.sum(self.A_row_counts == 0)),
            "n_unvisited_policy_rows": int(np.sum(self.policy_row_counts == 0)),
            "credible_level": self.credible_level,
            "prior": self.prior,
            "info": dict(self.info),
        }
        if self.intervals is not None:
            out["intervals"] = {k: v.tolist() for k, v in self.intervals.items()}
        return out


def transition_counts(trajectory: Trajectory, n_states: int, n_actions: int) -> np.ndarray:
    """(M, M) float N[m, n] of the augmented chain, counted with one np.bincount.

    trajectory : y_0..y_n; n_states, n_actions : |X| and |U| (labels must be in range).
    """
    if not isinstance(trajectory, Trajectory):
        raise TypeError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    check_labels(trajectory, n_states, n_actions)
    M = n_states * n_actions
    m = trajectory.augmented(n_actions)
    return np.bincount(m[:-1] * M + m[1:], minlength=M * M).reshape(M, M).astype(float)


def _normalise_rows(counts: np.ndarray) -> np.ndarray:
    """counts / row sum along the last axis; uniform 1/K where the row sum is 0."""
    tot = counts.sum(axis=-1, keepdims=True)
    K = counts.shape[-1]
    return np.where(tot > 0, counts / np.where(tot > 0, tot, 1.0), 1.0 / K)


def marginal_counts(N: np.ndarray, n_states: int, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """From N (M, M): N_P (U, X, X) and N_mu (X, U) (module docstring)."""
    N4 = N.reshape(n_states, n_actions, n_states, n_actions)  # [i, u, j, u']
    N_P = N4.sum(axis=3).transpose(1, 0, 2)
    N_mu = N4.sum(axis=(0, 1))
    return N_P, N_mu


def estimate_from_counts(
    N: np.ndarray, n_states: int, n_actions: int, *, method: str = "mle", info: dict | None = None
) -> Estimate:
    """The count MLE from transition counts N (M, M) (module docstring).

    n_states, n_actions : |X| and |U| (M = X*U); method : label stored in the Estimate;
    info : extra diagnostics stored with it."""
    N = np.asarray(N, dtype=float)
    M = n_states * n_actions
    if N.shape != (M, M):
        raise ValueError(f"transition counts must have shape (M, M) = {(M, M)}, got {N.shape}")
    N_P, N_mu = marginal_counts(N, n_states, n_actions)
    n = float(N.sum())
    row = N.sum(axis=1)
    occ = (row / n if n > 0 else np.full(M, 1.0 / M)).reshape(n_states, n_actions)
    return Estimate(
        method=method,
        n_states=n_states,
        n_actions=n_actions,
        n_transitions=int(round(n)),
        transition_counts=N,
        A=_normalise_rows(N),
        P=_normalise_rows(N_P),
        policy=_normalise_rows(N_mu),
        occupation=occ,
        A_row_counts=row,
        policy_row_counts=N_mu.sum(axis=1),
        info=dict(info or {}),
    )


def estimate_mle(trajectory: Trajectory, n_states: int, n_actions: int) -> Estimate:
    """Count MLE of A, P_ij(u) and mu from an observed trajectory (eq:MLE, eq:MLESol).

    trajectory : y_0..y_n; n_states, n_actions : |X| and |U| (labels must be in range).
    Unvisited rows hold 1/K and have zero row count (see the module docstring).
    """
    return estimate_from_counts(
        transition_counts(trajectory, n_states, n_actions), n_states, n_actions
    )


@dataclass(frozen=True)
class DirichletPrior:
    """Symmetric Dirichlet concentrations for the rows of A, P and mu (each > 0).

    1.0 is the uniform (Laplace) prior, 0.5 the Jeffreys prior of a multinomial row.
    """

    A: float = 1.0
    P: float = 1.0
    policy: float = 1.0

    def __post_init__(self) -> None:
        for name in ("A", "P", "policy"):
            a = getattr(self, name)
            if not (np.isfinite(a) and a > 0):
                raise ValueError(f"DirichletPrior.{name} must be a finite number > 0, got {a!r}")


def estimate_bayes(
    trajectory: Trajectory,
    n_states: int,
    n_actions: int,
    prior: float | DirichletPrior = 1.0,
    *,
    level: float = 0.95,
) -> Estimate:
    """Dirichlet-posterior estimate: posterior means and equal-tailed credible intervals.

    trajectory : y_0..y_n; n_states, n_actions : |X| and |U|.
    prior : one concentration for every row of A, P and mu, or a :class:`DirichletPrior`.
    level : credible level of the marginal intervals, 0 < level < 1.
    The posterior of each row is Dirichlet(counts + alpha); ``A``, ``P`` and ``policy`` are
    its means and ``intervals[name]`` (2, ...) the Beta-marginal quantiles (module doc).
    """
    if not isinstance(prior, DirichletPrior):
        prior = DirichletPrior(float(prior), float(prior), float(prior))
    mle = estimate_mle(trajectory, n_states, n_actions)
    N = mle.transition_counts
    N_P, N_mu = marginal_counts(N, n_states, n_actions)
    A, A_iv = dirichlet_posterior(N, prior.A, level=level)
    P, P_iv = dirichlet_posterior(N_P, prior.P, level=level)
    mu, mu_iv = dirichlet_posterior(N_mu, prior.policy, level=level)
    return Estimate(
        method="bayes",
        n_states=n_states,
        n_actions=n_actions,
        n_transitions=mle.n_transitions,
        transition_counts=N,
        A=A,
        P=P,
        policy=mu,
        occupation=mle.occupation,
        A_row_counts=mle.A_row_counts,
        policy_row_counts=mle.policy_row_counts,
        intervals={"A": A_iv, "P": P_iv, "policy": mu_iv},
        credible_level=level,
        prior={"A": prior.A, "P": prior.P, "policy": prior.policy},
    )
