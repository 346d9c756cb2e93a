r"""Steps 5-6 of the pipeline: what the adversary learns from a closed loop, predicted and
realised.

- :func:`adversary_view`: the adversary observes y_k = (x_k, u_k) and estimates the plan
  and P by the count MLE (eq:MLE); its total-variation errors against the radar's model,
  unvisited rows scored "uniform" (:func:`adversary.estimation_error`);
- :func:`trajectory_stats`: occupation, average cost and the adversary's errors of one
  trajectory;
- :func:`predict_closed_loop`: for posterior draws of (P, c), a Markov chain of the
  closed-loop length under the plan gives the predictive law of those statistics
  (the parameter's and the finite sample's spread), with equal-tailed intervals;
- :func:`compare_realised`: where the realised closed loop falls in that law.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import adversary
import control


@dataclass(frozen=True)
class AdversaryView:
    """The adversary's count MLE of a trajectory and its errors against the truth."""

    estimate: adversary.Estimate
    error: adversary.ErrorReport
    n_samples: int


def adversary_view(
    states: np.ndarray, actions: np.ndarray, P: np.ndarray, policy: np.ndarray
) -> AdversaryView:
    """MLE of (mu, P) from states/actions (n+1,) and its errors against (P, policy)."""
    U, X = P.shape[0], P.shape[1]
    est = adversary.estimate_mle(adversary.Trajectory(states, actions), X, U)
    err = adversary.estimation_error(est, adversary.TrueModel(P, policy), "uniform")
    return AdversaryView(est, err, int(np.asarray(states).size - 1))


@dataclass(frozen=True)
class ClosedLoopStats:
    """Occupation (X, U), average cost, adversary TV errors (policy, P) of one trajectory."""

    occupation: np.ndarray
    cost: float
    tv_policy: float
    tv_P: float


def occupation(
    states: np.ndarray, actions: np.ndarray, n_states: int, n_actions: int
) -> np.ndarray:
    """(X, U) fraction of the n transitions of states/actions (n+1,) made from (i, u)."""
    occ = np.zeros((n_states, n_actions))
    np.add.at(occ, (states[:-1], actions[:-1]), 1.0)
    return occ / max(states.size - 1, 1)


def trajectory_stats(
    states: np.ndarray, actions: np.ndarray, costs: np.ndarray, P: np.ndarray, policy: np.ndarray
) -> tuple[ClosedLoopStats, AdversaryView]:
    """Statistics of a closed-loop trajectory (states, actions (n+1,), costs (n,))."""
    U, X = P.shape[0], P.shape[1]
    occ = occupation(states, actions, X, U)
    view = adversary_view(states, actions, P, policy)
    return ClosedLoopStats(
        occ, float(np.mean(costs)), view.error.policy.tv_sum, view.error.P.tv_sum
    ), view


def predict_closed_loop(
    emp: control.EmpiricalMDP,
    policy: np.ndarray,
    n: int,
    rng: np.random.Generator,
    *,
    n_draws: int = 1000,
    level: float = 0.99,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(predictive summary, per-draw values) of the closed-loop statistics (module doc); a
    fitted Dirichlet alpha is drawn too (:meth:`control.EmpiricalMDP.draw_alpha`)."""
    Ps = emp.draw_P(rng, n_draws, emp.draw_alpha(rng, n_draws))
    X, U = emp.n_states, emp.n_actions
    occ, cost, tvp, tvP = [], [], [], []
    for d in range(n_draws):
        mdp = control.MDP(Ps[d], emp.cost)
        traj = adversary.sample_trajectory(mdp, policy, n, rng)
        s, a = traj.states, traj.actions
        c_mean = emp.cost + emp.cost_se * rng.standard_normal((X, U))
        costs = np.empty(n)
        pair = s[:n] * U + a[:n]
        for p in np.unique(pair):  # bootstrap the per-epoch spread of each pair
            idx = np.flatnonzero(pair == p)
            smp = emp.cost_samples[p]
            i, u = divmod(int(p), U)
            costs[idx] = smp[rng.integers(smp.size, size=idx.size)] - emp.cost[i, u] + c_mean[i, u]
        st, _ = trajectory_stats(s, a, costs, emp.P, policy)
        occ.append(st.occupation)
        cost.append(st.cost)
        tvp.append(st.tv_policy)
        tvP.append(st.tv_P)
    occ = np.array(occ)
    mean_occ = occ.mean(axis=0)
    tail = (1 - level) / 2

    def q(v):
        return [float(np.quantile(v, tail)), float(np.quantile(v, 1 - tail))]

    occ_dist = 0.5 * np.abs(occ - mean_occ).sum(axis=(1, 2))
    summary = {
        "n_draws": n_draws,
        "level": level,
        "n_epochs": n,
        "occupation_mean": mean_occ,
        "occupation_lower": np.quantile(occ, tail, axis=0),
        "occupation_upper": np.quantile(occ, 1 - tail, axis=0),
        "occupation_tv_interval": q(occ_dist),
        "cost_mean": float(np.mean(cost)),
        "cost_interval": q(cost),
        "tv_policy_mean": float(np.mean(tvp)),
        "tv_policy_interval": q(tvp),
        "tv_P_mean": float(np.mean(tvP)),
        "tv_P_interval": q(tvP),
    }
    draws = {
        "cost": np.array(cost),
        "occupation_tv": occ_dist,
        "adversary_tv_policy": np.array(tvp),
        "adversary_tv_P": np.array(tvP),
    }
    return summary, draws


def compare_realised(
    real: ClosedLoopStats, pred: dict[str, Any], draws: dict[str, np.ndarray]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the realised values with their predictive quantiles, which fall inside their
    predicted intervals)."""
    occ_tv = 0.5 * float(np.abs(real.occupation - pred["occupation_mean"]).sum())
    values = {
        "cost": real.cost,
        "occupation_tv": occ_tv,
        "adversary_tv_policy": real.tv_policy,
        "adversary_tv_P": real.tv_P,
    }
    # where the realised value falls in its predictive law (fraction of draws below it)
    quantile = {k: float(np.mean(draws[k] < v)) for k, v in values.items()}

    def within(v: float, iv: list[float]) -> bool:
        return iv[0] <= v <= iv[1]

    inside = {
        "cost": within(real.cost, pred["cost_interval"]),
        "adversary_tv_policy": within(real.tv_policy, pred["tv_policy_interval"]),
        "adversary_tv_P": within(real.tv_P, pred["tv_P_interval"]),
        "occupation_tv": occ_tv <= pred["occupation_tv_interval"][1],
        "occupation_entries_inside": float(
            np.mean(
                (real.occupation >= pred["occupation_lower"] - 1e-12)
                & (real.occupation <= pred["occupation_upper"] + 1e-12)
            )
        ),
    }
    realised = {
        "occupation": real.occupation,
        "cost": real.cost,
        "adversary_tv_policy": real.tv_policy,
        "adversary_tv_P": real.tv_P,
        "occupation_tv_to_predicted_mean": occ_tv,
        "predictive_quantile": quantile,
    }
    return realised, inside
