r"""Fisher information of misread observations about (mu, P), by the score's covariance.

An adversary that misreads the radar's states or actions (a :class:`Confusion`: an
intercept receiver's classifier, say) observes a hidden Markov model (:mod:`adversary.em`).
What it can learn per epoch is the Fisher information of the observed sequence o about the
structured parameters theta = (mu, P) (the order of ``control.fisher.fim(params=
"structured")``), computed here from Fisher's identity: the observed-data score is the
conditional expectation of the complete-data score,

    d/dtheta log p(o | theta) = E[ d/dtheta log p(y, o | theta) | o ],

which for the free entries (the last of each row dependent) of P_i.(u) and mu(.|j) is

    s_{P, iuj} = E[N_iuj | o] / P_ij(u) - E[N_iuX | o] / P_iX(u),
    s_{mu, ju} = E[M_ju | o] / mu(u|j) - E[M_jU | o] / mu(U|j),

with the expected counts from one forward-backward pass at the true theta
(:func:`adversary.em.forward_backward`; the initial law of y_0 is held at the stationary
law, a fixed nuisance). Over R sequences of N transitions drawn from the true model,
F_N = mean_r(s_r s_r^T) / N estimates the per-transition information (E s = 0 at the
truth), with entrywise standard errors by the CLT over runs. With an identity confusion the
score is the label adversary's and F_N -> ``control.fisher.fim`` exactly (the score
increments are martingale differences from a stationary start); a noisy confusion can only
lose information (data processing: F_int <= F_label in the Loewner order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control import MDP, stationary_occupation

from .em import _structured_A, forward_backward
from .em_joint import joint_score
from .estimate import marginal_counts
from .trajectory import Confusion, Trajectory, observe, sample_trajectory


def observed_score(
    observed: Trajectory, mu: np.ndarray, P: np.ndarray, confusion: Confusion
) -> np.ndarray:
    """The observed-data score at (mu, P) of ``observed`` (module doc), structured order:
    mu(u|j) (u < U-1) at j*(U-1) + u, then P_ij(u) (j < X-1) at X(U-1) + (i*U + u)*(X-1) + j.

    observed : the misread trajectory; mu (X, U), P (U, X, X) : the parameters at which the
    score is taken; confusion : the :class:`Confusion` the labels were read through."""
    mu, P = np.asarray(mu, float), np.asarray(P, float)
    U, X, _ = P.shape
    B = confusion.emission(X, U)
    pi = stationary_occupation(P, mu)
    Bo = B[:, confusion.observed_index(observed, U)].T
    xi, _, _ = forward_backward(_structured_A(mu, P), pi.ravel(), Bo)
    xP, xmu = marginal_counts(xi, X, U)  # (U, X, X) E[N_iuj], (X, U) E[M_ju]
    s_mu = xmu[:, :-1] / mu[:, :-1] - (xmu[:, -1] / mu[:, -1])[:, None]  # (X, U-1)
    rP = xP / P  # (U, X, X)
    s_P = rP[..., :-1] - rP[..., -1:]  # (U, X, X-1)
    return np.concatenate([s_mu.ravel(), s_P.transpose(1, 0, 2).ravel()])


@dataclass(frozen=True)
class ObservedFIM:
    """Per-transition Fisher information of the observed sequence (module doc).

    F : (r, r) estimate mean_r(s s^T) / N; std_error : (r, r) its entrywise standard error
    across runs; scores : (R, r) the runs' scores s_r / sqrt(N) (for the sampling error of
    any function of F); n_steps : N; n_runs : R."""

    F: np.ndarray
    std_error: np.ndarray
    scores: np.ndarray
    n_steps: int
    n_runs: int


def observed_fim(
    mdp: MDP,
    policy: np.ndarray,
    confusion: Confusion,
    *,
    n_steps: int,
    n_runs: int,
    rng: np.random.Generator,
    with_state_confusion: bool = False,
) -> ObservedFIM:
    """Monte Carlo F_N of the sequence the adversary reads through ``confusion`` when the
    radar runs ``policy`` on ``mdp`` (module doc).

    n_steps : transitions N per simulated sequence; n_runs : sequences R; rng : the source
    of the trajectories and of the misreadings; with_state_confusion : also the entries
    Cs[i, i'] (i' < X-1) of the state confusion, estimated jointly
    (:func:`adversary.estimate_em_joint`; score :func:`adversary.em_joint.joint_score`)."""
    if int(n_steps) != n_steps or n_steps < 2 or int(n_runs) != n_runs or n_runs < 2:
        raise ValueError(
            f"observed_fim: n_steps = {n_steps!r} and n_runs = {n_runs!r} must be >= 2"
        )
    mu = np.asarray(policy, float)
    scores = []
    for _ in range(int(n_runs)):
        traj = sample_trajectory(mdp, mu, int(n_steps), rng)
        obs = observe(traj, confusion, rng) if _noisy(confusion) else traj
        if with_state_confusion:
            X, U = mdp.n_states, mdp.n_actions
            Cs = np.eye(X) if confusion.states is None else confusion.states
            Ca = np.eye(U) if confusion.actions is None else confusion.actions
            s = joint_score(obs, mu, mdp.P, Cs, Ca)
        else:
            s = observed_score(obs, mu, mdp.P, confusion)
        scores.append(s / np.sqrt(n_steps))
    scores = np.asarray(scores)
    outer = scores[:, :, None] * scores[:, None, :]
    return ObservedFIM(
        F=outer.mean(axis=0),
        std_error=outer.std(axis=0, ddof=1) / np.sqrt(n_runs),
        scores=scores,
        n_steps=int(n_steps),
        n_runs=int(n_runs),
    )


def _noisy(c: Confusion) -> bool:
    return c.states is not None or c.actions is not None
