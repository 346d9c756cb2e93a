"""The listening adversary rebuilt from a run's MCAP alone (``mfrsim replay``;
docs/intercept.md).

From /adversary/listener (the trained classifier, the state view and both confusions) and
/adversary/classified (each closed-loop epoch's features and state view) the replay
re-classifies every epoch and re-infers its state (and checks both against the logged
values), runs EM with the logged confusion on that sequence (:func:`adversary.estimate_em`)
and scores it against the radar's model as replay rebuilt it (the empirical P and the
masked plan), beside the label adversary on the same closed loop. /adversary/intercepts
gives, per mode, the fraction of dwells and pulses received, and /control/epoch the closed
loop's own confusion (true mode x classified).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.intercept.classify import ModeClassifier
from sim.intercept.listener import error_curve, listen_estimate
from sim.intercept.topics import LISTENER_TOPICS


def replay_listener(
    log, closed_epochs: np.ndarray, states, actions, P, policy, labels
) -> dict[str, Any] | None:
    """The replay's ``listening_adversary`` block, None when the log has no listener.

    closed_epochs : (n,) epoch indices of the closed loop; states, actions : the label
    adversary's (n+1,) trajectory; P (U, X, X), policy (X, U) : the radar's model."""
    from adversary import Confusion

    lst = log.records(LISTENER_TOPICS[2])
    cls_msgs = log.records(LISTENER_TOPICS[1])
    if not lst or not cls_msgs or P is None or policy is None:
        return None
    logged = lst[-1]
    tr = logged["training"]
    clf = ModeClassifier.from_dict(tr["classifier"])
    view_map = np.asarray(tr["view_map"], dtype=int)
    cls_msgs = sorted(cls_msgs, key=lambda m: m["epoch"])
    feats = np.array(
        [[np.nan if v is None else v for v in m["features"]] for m in cls_msgs], dtype=float
    )
    modes = clf.predict(feats)
    inferred = view_map[np.array([m["view"] for m in cls_msgs], dtype=int)]
    conf = Confusion(
        states=np.asarray(tr["confusion_states"]), actions=np.asarray(tr["confusion_actions"])
    )
    P, policy = np.asarray(P, float), np.asarray(policy, float)
    est, err = listen_estimate(inferred, modes, conf, P, policy)
    curve = error_curve(inferred, modes, conf, states, actions, P, policy)
    U = P.shape[0]
    pos = {int(k): i for i, k in enumerate(closed_epochs)}
    true = np.array([actions[pos[m["epoch"]]] for m in cls_msgs if m["epoch"] in pos], dtype=int)
    seen = np.array([modes[i] for i, m in enumerate(cls_msgs) if m["epoch"] in pos], dtype=int)
    counts = np.zeros((U, U + 1), dtype=int)
    np.add.at(counts, (true, seen), 1)
    logged_est = logged["estimate"]
    return {
        "available": True,
        "training": tr,
        "n_epochs": len(cls_msgs),
        "classified_matches_log": bool(np.array_equal(modes, [m["classified"] for m in cls_msgs])),
        "inferred_states_match_log": bool(
            np.array_equal(inferred, [m["inferred_state"] for m in cls_msgs])
        ),
        "closed_loop_confusion_counts": counts.tolist(),
        "classified_accuracy": float(np.mean(true == seen)) if true.size else None,
        "intercepts": _intercept_stats(log, labels),
        "estimate": {"policy": est.policy, "P": est.P, "info": est.info},
        "error": {"tv_policy": err.policy.tv_sum, "tv_P": err.P.tv_sum},
        "logged_error": logged["error"],
        "estimate_max_abs_diff_vs_log": float(
            max(
                np.max(np.abs(est.policy - np.asarray(logged_est["policy"]))),
                np.max(np.abs(est.P - np.asarray(logged_est["P"]))),
            )
        ),
        "error_curve": curve,
    }


def _intercept_stats(log, labels) -> dict[str, Any]:
    """Per mode: dwells and pulses emitted, the fractions received (/adversary/intercepts)."""
    U = len(labels)
    dw = np.zeros((U, 2))
    pu = np.zeros((U, 2))
    for m in log.records(LISTENER_TOPICS[0]):
        for d in m["dwells"]:
            u = int(d["mode"])
            if u >= U:
                continue
            dw[u] += (1, d["received"] > 0)
            pu[u] += (d["emitted"], d["received"])
    return {
        labels[u]: {
            "dwells": int(dw[u, 0]),
            "dwell_intercept_fraction": float(dw[u, 1] / dw[u, 0]) if dw[u, 0] else None,
            "pulse_intercept_fraction": float(pu[u, 1] / pu[u, 0]) if pu[u, 0] else None,
        }
        for u in range(U)
    }
