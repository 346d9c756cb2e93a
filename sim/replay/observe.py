r"""Replay, part 3: an adversary that misreads what it sees (scenario ``[adversary]``).

The scenario's ``adversary.sinr_noise_db`` (sigma, dB) and ``adversary.action_confusion``
(c) describe an imperfect observer; `mfrsim run` does not use them (its adversary reads
the true labels), so replay applies them to the logged closed loop:

* **states**: the adversary measures rho_k + sigma n_k (n_k ~ N(0, 1), independent) and
  bins it on the run's grid and ``bin_map``; x_k of the closed loop is the bin of the
  previous epoch's rho (x_0: the last epoch before the closed loop);
* **actions**: u_k is read correctly with probability 1 - c, otherwise as one of the other
  |U| - 1 actions uniformly: Ca = (1 - c) I + c/(|U| - 1) (1 1^T - I).

The adversary then estimates by the count MLE on what it read (biased) and by EM with the
confusion matrices known (:func:`adversary.estimate_em`). The state confusion Cs[i, i'] is
the mean, over the logged epochs whose rho falls in state i, of
P(bin_map[bin(rho + sigma n)] = i') = sum over the raw bins b of state i' of
Phi((e_{b+1} - rho)/sigma) - Phi((e_b - rho)/sigma), the end bins open (values are clipped
to them). EM assumes a misread that depends on the state only; with SINR noise it depends
on rho within the bin, so Cs is the bin average and EM's model is an approximation there
(exact for the action confusion).
"""

from __future__ import annotations

import numpy as np
from scipy import special

import adversary
import control


def action_confusion_matrix(n_actions: int, p: float) -> np.ndarray:
    """(U, U) Ca[u, u~]: correct with probability 1 - p, else uniform over the others."""
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"action_confusion = {p!r} must be in [0, 1]")
    if n_actions < 2:
        return np.eye(n_actions)
    off = p / (n_actions - 1)
    return np.full((n_actions, n_actions), off) + (1.0 - p - off) * np.eye(n_actions)


def raw_bin_probabilities(
    sinr_db: np.ndarray, grid: control.StateGrid, sigma_db: float
) -> np.ndarray:
    """(n, n_bins) P(grid.bin(rho_k + sigma n) = b) for each rho_k (end bins open)."""
    rho = np.asarray(sinr_db, dtype=float)[:, None]
    e = grid.edges_db.copy()
    e[0], e[-1] = -np.inf, np.inf
    cdf = special.ndtr((e[None, :] - rho) / sigma_db)
    return np.diff(cdf, axis=1)


def state_confusion_matrix(
    sinr_db: np.ndarray, grid: control.StateGrid, bin_map: np.ndarray, sigma_db: float
) -> np.ndarray:
    """(X, X) Cs[i, i'] averaged over the epochs whose rho is in state i (module doc).

    sinr_db : (n,) measured rho of the epochs; bin_map (n_bins,) raw bin -> state.
    A state with no epoch keeps the identity row.
    """
    bin_map = np.asarray(bin_map, dtype=int)
    X = int(bin_map.max()) + 1
    if not sigma_db > 0:
        return np.eye(X)
    pr = raw_bin_probabilities(sinr_db, grid, sigma_db)  # (n, n_bins)
    to_state = np.zeros((grid.n_bins, X))
    to_state[np.arange(grid.n_bins), bin_map] = 1.0
    ps = pr @ to_state  # (n, X)
    true = bin_map[grid.bin(sinr_db)]
    C = np.eye(X)
    for i in range(X):
        sel = true == i
        if sel.any():
            C[i] = ps[sel].mean(axis=0)
    return C / C.sum(axis=1, keepdims=True)


def misread(
    states: np.ndarray,
    actions: np.ndarray,
    state_sinr_db: np.ndarray,
    grid: control.StateGrid,
    bin_map: np.ndarray,
    *,
    n_actions: int,
    sigma_db: float,
    action_confusion: float,
    rng: np.random.Generator,
) -> adversary.Trajectory:
    """What the noisy adversary records of the closed loop (module doc).

    states, actions : (n+1,) true x_k (reachable states) and u_k; state_sinr_db : (n+1,)
    the rho whose bin is x_k. Draws n+1 normals (if sigma > 0), then the action misreads
    through :func:`adversary.observe` (if c > 0).
    """
    states = np.asarray(states, dtype=int)
    bin_map = np.asarray(bin_map, dtype=int)
    if sigma_db > 0:
        noisy = np.asarray(state_sinr_db, float) + sigma_db * rng.standard_normal(states.size)
        obs_states = bin_map[grid.bin(noisy)]
    else:
        obs_states = states
    traj = adversary.Trajectory(obs_states, np.asarray(actions, dtype=int))
    if action_confusion > 0:
        ca = action_confusion_matrix(n_actions, action_confusion)
        traj = adversary.observe(traj, adversary.Confusion(actions=ca), rng)
    return traj
