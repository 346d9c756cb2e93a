r"""Replay, part 3: what the adversary learns from the replayed closed loop -- its MLE and
Dirichlet estimates with their errors (against the logged estimate), its error against N
(observed prefixes and Monte Carlo with the CRB), and the misreading adversary of
:mod:`sim.replay.observe`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import adversary
import control
from sim.analysis.seeds import replay_streams
from sim.jsonio import to_json
from sim.replay.analyses import run_state
from sim.replay.observe import action_confusion_matrix, misread, state_confusion_matrix
from sim.replay.tables import PHASES, LoggedRun


def replay_seed(run: LoggedRun, cfg) -> int:
    """The Monte Carlo seed: the setting, else the run's seed, else 0."""
    return cfg.seed if cfg.seed is not None else (run.seed if run.seed is not None else 0)


def estimate_dict(est: adversary.Estimate, truth, with_iv: bool) -> dict[str, Any]:
    d: dict[str, Any] = {
        "policy": est.policy,
        "P": est.P,
        "occupation": est.occupation,
        "n_transitions": est.n_transitions,
        "unvisited_rows_A": int(np.sum(est.A_row_counts == 0)),
        "unvisited_states": int(np.sum(est.policy_row_counts == 0)),
    }
    if with_iv and est.intervals is not None:
        d["policy_interval"] = est.intervals["policy"]
        d["P_interval"] = est.intervals["P"]
        d["credible_level"] = est.credible_level
        d["prior"] = est.prior
    if truth is not None:
        for conv in ("uniform", "exclude"):
            e = adversary.estimation_error(est, truth, conv)
            d[f"error_{conv}"] = {
                "tv_policy": e.policy.tv_sum,
                "tv_P": e.P.tv_sum,
                "tv_A": e.A.tv_sum,
                "unvisited_P_rows": e.P.n_unvisited,
                "unvisited_policy_rows": e.policy.n_unvisited,
            }
    return d


def adversary_estimates(run: LoggedRun, traj, mdp, masked, adv_cfg, cfg, X: int, U: int):
    """The adversary's MLE and Dirichlet estimates of the closed loop, with their errors,
    against the logged estimate."""
    mle = adversary.estimate_mle(traj, X, U)
    bayes = adversary.estimate_bayes(
        traj, X, U, prior=adv_cfg.dirichlet_prior, level=cfg.bayes_level
    )
    truth = None
    if masked is not None and masked["policy"].shape == (X, U):
        truth = adversary.TrueModel(mdp["P"], masked["policy"])
    info: dict[str, Any] = {
        "available": True,
        "n_samples": int(traj.states.size - 1),
        "scenario_estimator": adv_cfg.estimator,
        "observes": "closed-loop (x_k, u_k), x_k the reachable state of the SINR bin",
        "truth": (
            "empirical P (posterior mean) and the logged masked plan" if truth is not None else None
        ),
        "mle": estimate_dict(mle, truth, False),
        "bayes": estimate_dict(bayes, truth, True),
    }
    if run.estimate is not None:
        lg = run.estimate
        info["logged"] = {
            "n_samples": lg.get("n_samples"),
            "n_samples_equal": lg.get("n_samples") == info["n_samples"],
            "policy_equal": to_json(mle.policy) == lg.get("policy"),
            "P_equal": to_json(mle.P) == lg.get("P"),
            "tv_policy_equal": (
                truth is not None
                and lg.get("tv_error_policy") == info["mle"]["error_uniform"]["tv_policy"]
            ),
            "tv_P_equal": (
                truth is not None and lg.get("tv_error_P") == info["mle"]["error_uniform"]["tv_P"]
            ),
        }
    else:
        info["logged"] = None
    return {"mle": mle, "bayes": bayes}, info


def error_vs_n(run: LoggedRun, traj, mdp, masked, adv_cfg, cfg, missing: list[str]):
    """The adversary's error against N: on prefixes of the closed loop, and by Monte Carlo
    with the Cramer-Rao prediction."""
    sizes = cfg.sample_sizes if cfg.sample_sizes is not None else tuple(adv_cfg.sample_sizes)
    n_trials = cfg.n_trials if cfg.n_trials is not None else int(adv_cfg.n_trials)
    seed = replay_seed(run, cfg)
    info: dict[str, Any] = {
        "sample_sizes": list(sizes),
        "n_trials": n_trials,
        "seed": seed,
        "unvisited": "uniform",
        "estimator": "mle",
    }
    if mdp is None or masked is None:
        info["reason"] = "needs the empirical MDP and the masked plan"
        return {}, None, info
    X, U = mdp["P"].shape[1], mdp["P"].shape[0]
    truth = adversary.TrueModel(mdp["P"], masked["policy"])
    observed = None
    if traj is not None:
        n_obs = traj.states.size - 1
        ns = [n for n in sizes if n < n_obs] + [n_obs]
        pol, Pe = [], []
        for n in ns:
            sub = adversary.Trajectory(traj.states[: n + 1], traj.actions[: n + 1])
            e = adversary.estimation_error(adversary.estimate_mle(sub, X, U), truth, "uniform")
            pol.append(e.policy.tv_sum)
            Pe.append(e.P.tv_sum)
        observed = {"n": np.array(ns), "policy": np.array(pol), "P": np.array(Pe)}
        info["observed"] = {
            "n": ns,
            "tv_policy": pol,
            "tv_P": Pe,
            "note": "one realisation: the first N epochs of the closed loop",
        }
    curves: dict[str, adversary.ErrorCurve] = {}
    if n_trials > 0:
        rng = replay_streams(seed)["error_curve"]
        m = control.MDP(mdp["P"], mdp["cost"])
        for comp in ("policy", "P"):
            curves[comp] = adversary.error_curve(
                m,
                masked["policy"],
                sizes,
                n_runs=n_trials,
                rng=rng,
                component=comp,
                unvisited="uniform",
            )
        info["monte_carlo"] = {c: cv.to_dict() for c, cv in curves.items()}
    return curves, observed, info


def noisy_adversary(run: LoggedRun, bins_seq, traj, mdp, masked, adv_cfg, cfg, X: int, U: int):
    """The misreading adversary of :mod:`sim.replay.observe` (if sigma > 0 or c > 0)."""
    epochs, scn = run.epochs, run.scenario

    sigma = cfg.sinr_noise_db if cfg.sinr_noise_db is not None else adv_cfg.sinr_noise_db
    c = cfg.action_confusion if cfg.action_confusion is not None else adv_cfg.action_confusion
    info: dict[str, Any] = {"sinr_noise_db": float(sigma), "action_confusion": float(c)}
    if sigma == 0 and c == 0:
        info["reason"] = "the adversary reads states and actions exactly"
        return info, {}
    if scn is None:
        info["reason"] = "needs the state grid of the scenario metadata"
        return info, {}
    if run_state(run) is not None:
        info["reason"] = (
            "the run's state has features beyond the SINR bin "
            f"({run_state(run)['features']}); the misreading model covers SINR-only states"
        )
        return info, {}
    grid = control.StateGrid(scn.control.n_states, scn.control.sinr_min_db, scn.control.sinr_max_db)
    sinr_of = {
        int(k): float(v)
        for ph in PHASES
        for k, v in zip(epochs[ph]["epoch"], epochs[ph]["sinr_db"], strict=True)
    }
    k0 = int(epochs["closed_loop"]["epoch"][0])
    if k0 - 1 not in sinr_of:
        info["reason"] = f"epoch {k0 - 1} (whose SINR is the first closed-loop state) missing"
        return info, {}
    rho = np.append(sinr_of[k0 - 1], epochs["closed_loop"]["sinr_db"])
    if not np.array_equal(grid.bin(rho), bins_seq):
        info["reason"] = "the logged SINRs do not bin to the logged states"
        return info, {}
    seed = replay_seed(run, cfg)
    rng = replay_streams(seed)["misreading"]
    obs = misread(
        traj.states,
        traj.actions,
        rho,
        grid,
        mdp["bin_map"],
        n_actions=U,
        sigma_db=float(sigma),
        action_confusion=float(c),
        rng=rng,
    )
    all_rho = np.concatenate([epochs[ph]["sinr_db"] for ph in PHASES])
    Cs = state_confusion_matrix(all_rho, grid, mdp["bin_map"], float(sigma))
    Ca = action_confusion_matrix(U, float(c))
    conf = adversary.Confusion(states=Cs if sigma > 0 else None, actions=Ca if c > 0 else None)
    naive = adversary.estimate_mle(obs, X, U)
    em = adversary.estimate_em(obs, X, U, conf)
    truth = None
    if masked is not None and masked["policy"].shape == (X, U):
        truth = adversary.TrueModel(mdp["P"], masked["policy"])
    info.update(
        seed=seed,
        misread_states=int(np.sum(obs.states != traj.states)),
        misread_actions=int(np.sum(obs.actions != traj.actions)),
        n_observations=int(obs.states.size),
        state_confusion=Cs,
        action_confusion_matrix=Ca,
        observed_states=obs.states,
        observed_actions=obs.actions,
        mle_on_misread=estimate_dict(naive, truth, False),
        em=estimate_dict(em, truth, False) | {"info": em.info},
    )
    return info, {"mle_misread": naive, "em": em}
