r"""The study point "listener" (issue 19, item 6): receiver physics -> what a listening
adversary learns about the masked plan.

Per point (one seed): the engine point's pipeline up to the masked plan (``warmup_epochs``
then ``run.exploration_epochs``, ``sim.analysis.plans.estimate_mdp``, the scenario's masked
plan, as ``mfrsim run``); then the listener of ``[adversary.receiver]`` is trained on
labelled emissions of the same scenario (``sim.intercept.train_listener``: its own seed from
the run's ``listener`` stream; LDA mode classifier with "not intercepted", 2-fold
cross-validated confusion Ca, U x (U+1)). What the listener learns about the plan, with the
radar's state read exactly (an upper bound on the receiver's knowledge: its own state view
is reported as ``listener_state_accuracy`` but not used) and the mode read through Ca:

* ``listener_logdet_mu``: log det of the efficient information about mu per transition
  (``control.intercept_logdet(block="policy")``, closed form) of the masked plan on P_hat;
  ``label_logdet_mu`` the same for the label adversary (``structured_mu``); their
  difference ``listener_info_loss`` (nats; +inf when the listener learns nothing) and
  ``listener_info_share`` = exp(-loss / (X(U-1))), the geometric mean of the generalised
  eigenvalues of the listener's against the label adversary's information about mu: in
  [0, 1] by data processing, 0 for a receiver that hears nothing;
* ``listener_tv_policy``, ``listener_tv_P``: ``adversary_epochs`` transitions sampled from
  (P_hat, masked plan), their modes read through Ca, and estimated by
  ``adversary.estimate_em_joint`` with Cs = I (the closed-form E-step) and a Dirichlet(2)
  MAP (an uninformative sequence leaves the uniform prior mean); mean TV per row of mu and
  P (unvisited rows scored as uniform, as the engine point's ``adversary_tv_*``);
  ``label_tv_policy``, ``label_tv_P`` the count MLE on the same trajectory's labels;
  ``prior_tv_policy`` the prior mean's (uniform plan's) error, what a listener that hears
  nothing keeps;
* ``listener_intercept_fraction`` (training epochs with a detected pulse),
  ``listener_mode_accuracy`` (sum_u pi_U(u) Ca[u, u] under the masked plan).
"""

from __future__ import annotations

import copy

import numpy as np

import adversary
import control
from sim.analysis.closed_loop import adversary_view
from sim.analysis.plans import scenario_plans
from sim.intercept import listener_rngs, train_listener
from sim.study.measures import finite

LISTENER_QUANTITIES: tuple[str, ...] = (
    "listener_intercept_fraction",
    "listener_mode_accuracy",
    "listener_state_accuracy",
    "listener_logdet_mu",
    "label_logdet_mu",
    "listener_info_loss",
    "listener_info_share",
    "listener_tv_policy",
    "listener_tv_P",
    "label_tv_policy",
    "label_tv_P",
    "prior_tv_policy",
    "reachable_states",
)

#: the MAP's symmetric Dirichlet concentration (docstring)
LISTENER_PRIOR = 2.0


def listener_quantities(emp, pi, training, n: int, rng) -> dict:
    """The module doc's quantities for the masked plan ``pi`` on ``emp`` (P_hat)."""
    P = emp.P
    U, X = P.shape[0], P.shape[1]
    Ca = training.confusion_actions
    mu = control.fisher.policy_from_occupation(pi)
    li = control.intercept_logdet(pi, P, Ca, "policy")
    ll = control.fisher.logdet(pi, P, "structured", "policy")
    traj = adversary.sample_trajectory(control.MDP(P=P, c=np.ones((X, U))), mu, n, rng)
    obs = adversary.observe(traj, adversary.Confusion(actions=Ca), rng)
    est = adversary.estimate_em_joint(obs, X, U, Ca, np.eye(X), prior=LISTENER_PRIOR).estimate
    truth = adversary.TrueModel(P, mu)
    err = adversary.estimation_error(est, truth, "uniform")
    lab = adversary_view(traj.states, traj.actions, P, mu).error
    pu = pi.sum(axis=0)
    return {
        "listener_intercept_fraction": float(
            np.mean([m["intercept_fraction"] for m in training.per_mode.values()])
        ),
        "listener_mode_accuracy": float(np.sum(pu * np.diag(Ca[:, :U]))),
        "listener_state_accuracy": float(
            np.sum(pi.sum(axis=1) * np.diag(training.confusion_states))
        ),
        "listener_logdet_mu": finite(li),
        "label_logdet_mu": finite(ll),
        "listener_info_loss": finite(ll - li) if np.isfinite(ll) else None,
        "listener_info_share": float(np.exp((li - ll) / (X * (U - 1))))
        if np.isfinite(ll)
        else None,
        "listener_tv_policy": err.policy.tv_mean,
        "listener_tv_P": err.P.tv_mean,
        "label_tv_policy": lab.policy.tv_mean,
        "label_tv_P": lab.P.tv_mean,
        "prior_tv_policy": 0.5 * float(np.abs(mu - 1.0 / U).sum(axis=1).mean()),
    }


def listener_point(scenario: dict, seed: int, analysis: dict) -> dict:
    """The listener point (module doc)."""
    from sim.study.points import LISTENER_POINT, explore_point

    settings = LISTENER_POINT.settings(analysis)
    data = copy.deepcopy(scenario)
    data.setdefault("adversary", {}).setdefault("receiver", {})["enabled"] = True
    scn, eng, _, emp = explore_point(data, seed, settings)
    masked = scenario_plans(emp, scn.control)["masked"]
    train_rng, _ = listener_rngs(scn.seed)
    training = train_listener(scn, {}, emp.bin_map, emp.n_states, train_rng)
    q = listener_quantities(
        emp, masked.pi, training, int(settings["adversary_epochs"]), eng.rng["adversary"]
    )
    q["reachable_states"] = float(emp.n_states)
    details = {
        "confusion_actions": training.confusion_actions.tolist(),
        "confusion_states": training.confusion_states.tolist(),
        "per_mode": training.per_mode,
        "masked_pi": masked.pi.tolist(),
        "bins": emp.bins.tolist(),
    }
    return {"quantities": q, "details": details}
