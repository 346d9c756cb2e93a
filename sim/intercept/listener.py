r"""The listening adversary in ``mfrsim run`` (issue 19; docs/intercept.md).

1. **Training** (:func:`train_listener`): the same scenario (as run) with its own seed —
   drawn from the run's ``listener`` stream (``sim.analysis.seeds``, spawned after the
   run's streams, so the run's numbers do not change) — runs ``2 |U|`` warm-up epochs and
   ``training_epochs`` exploration epochs with actions drawn uniformly; the receiver
   intercepts every exploration epoch. These labelled emissions (true mode, true state)
   train the :class:`~sim.intercept.classify.ModeClassifier` and the
   :class:`~sim.intercept.classify.StateView`, and their 2-fold cross-validated confusions
   C_a (U x (U+1), the last column "not intercepted") and C_s (X x X) are the adversary's
   known confusion.
2. **Listening** (:func:`listen`): the receiver intercepts the closed loop's epochs (the
   same ``listener`` stream's noise); per epoch k the classified mode u~_k and the inferred
   state x~_k; EM with the confusion known (:func:`adversary.estimate_em`) estimates
   (mu, P) from (x~_k, u~_k), k = 0..n-1; its total-variation errors against the radar's
   model (:func:`adversary.estimation_error`, unvisited rows "uniform") stand beside the
   label adversary's count MLE on the same closed loop, at the full length and at the
   prefixes n/8, n/4, n/2.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

import adversary
from sim.analysis.closed_loop import adversary_view
from sim.analysis.seeds import RUN_STREAMS, streams
from sim.intercept.classify import (
    ModeClassifier,
    StateView,
    confusion,
    cross_validated,
    n_views,
    view_index,
)
from sim.intercept.receiver import EpochIntercepts, Interceptor

#: the listener's stream, spawned after the run's (sim.analysis.seeds)
LISTENER_STREAMS = (*RUN_STREAMS, "listener")


def listener_rng(seed: int) -> np.random.Generator:
    """The run's ``listener`` generator."""
    return streams(seed, LISTENER_STREAMS)["listener"]


class InterceptObserver:
    """An engine observer: the receiver's view of every epoch of the given phases, kept in
    order (``items``: (record, EpochIntercepts)) and handed to ``on_epoch``."""

    def __init__(self, interceptor: Interceptor, rng, phases: tuple[str, ...], on_epoch=None):
        self.interceptor, self.rng, self.phases = interceptor, rng, phases
        self.on_epoch = on_epoch
        self.items: list[tuple[Any, EpochIntercepts]] = []

    def __call__(self, rec) -> None:
        if rec.phase not in self.phases:
            return
        ic = self.interceptor.epoch(rec, self.rng)
        self.items.append((rec, ic))
        if self.on_epoch is not None:
            self.on_epoch(rec, ic)


def epoch_view(item: tuple[Any, EpochIntercepts]) -> int:
    rec, ic = item
    st = rec.result.scene_states[0]
    return view_index(ic.range_class, st.jammer_on, st.jammer_on.size)


@dataclass(frozen=True, eq=False)
class ListenerTraining:
    """What the listener learnt from its labelled emissions (module doc)."""

    classifier: ModeClassifier
    state_view: StateView
    confusion_actions: np.ndarray  # (U, U+1)
    confusion_states: np.ndarray  # (X, X)
    n_epochs: int
    seed: int
    per_mode: dict

    def confusion(self) -> adversary.Confusion:
        return adversary.Confusion(states=self.confusion_states, actions=self.confusion_actions)

    def to_dict(self) -> dict:
        return {
            "classifier": self.classifier.to_dict(),
            "view_map": self.state_view.view_map.tolist(),
            "confusion_actions": self.confusion_actions.tolist(),
            "confusion_states": self.confusion_states.tolist(),
            "n_epochs": self.n_epochs,
            "seed": self.seed,
            "per_mode": self.per_mode,
        }


def make_interceptor(engine) -> Interceptor:
    """The scenario's receiver on ``engine``'s physics and background raster."""
    return Interceptor(
        engine.scenario.adversary.receiver,
        engine.physics,
        engine.epoch_config.background_mode,
    )


def train_listener(
    scenario, engine_kwargs: dict, bin_map: np.ndarray, n_states: int, rng: np.random.Generator
) -> ListenerTraining:
    """Step 1 of the module doc. ``engine_kwargs``: the run's Engine settings (fidelity,
    background, epoch_options); ``bin_map``: grid bin -> the run's state index."""
    from sim.engine import Engine  # here: sim.engine is heavy and the run has it loaded

    section = scenario.adversary.receiver
    seed = int(rng.integers(2**63 - 1))
    scn = scenario.replace(run=dataclasses.replace(scenario.run, seed=seed))
    eng = Engine(scn, **engine_kwargs)
    obs = InterceptObserver(make_interceptor(eng), rng, ("exploration",))
    eng.observers = (obs,)
    U = eng.n_actions
    eng.warm_up(2 * U)
    eng.explore(section.training_epochs, rule="uniform")
    items = obs.items
    feats = np.array([ic.features for _, ic in items])
    modes = np.array([rec.action for rec, _ in items])
    states = np.asarray(bin_map)[np.array([rec.state_bin for rec, _ in items])]
    views = np.array([epoch_view(it) for it in items])
    n_jam = items[0][0].result.scene_states[0].jammer_on.size
    nv = n_views(obs.interceptor.n_range_classes, n_jam)
    n = len(items)
    cls_pred = cross_validated(
        lambda idx: ModeClassifier.fit(feats[idx], modes[idx], U),
        lambda m, idx: m.predict(feats[idx]),
        n,
    )
    st_pred = cross_validated(
        lambda idx: StateView.fit(views[idx], states[idx], nv, n_states),
        lambda m, idx: m.predict(views[idx]),
        n,
    )
    per_mode = {}
    for u in range(U):
        sel = [ic for rec, ic in items if rec.action == u]
        got = [ic for ic in sel if ic.intercepted]
        own = np.concatenate([ic.snr_db[ic.mode == u] for ic in sel]) if sel else np.zeros(0)
        own = own[np.isfinite(own)]
        per_mode[eng.action_labels[u]] = {
            "epochs": len(sel),
            "intercept_fraction": len(got) / max(len(sel), 1),
            "dwell_snr_db_median": float(np.median(own)) if own.size else None,
            "dwell_snr_db_max": float(own.max()) if own.size else None,
        }
    return ListenerTraining(
        classifier=ModeClassifier.fit(feats, modes, U),
        state_view=StateView.fit(views, states, nv, n_states),
        confusion_actions=confusion(modes, cls_pred, U, U + 1),
        confusion_states=confusion(states, st_pred, n_states, n_states),
        n_epochs=n,
        seed=seed,
        per_mode=per_mode,
    )


def observed_sequence(
    training: ListenerTraining, items: list[tuple[Any, EpochIntercepts]]
) -> tuple[np.ndarray, np.ndarray]:
    """(inferred states, classified modes) of the listened epochs, in order."""
    feats = np.array([ic.features for _, ic in items])
    views = np.array([epoch_view(it) for it in items])
    return training.state_view.predict(views), training.classifier.predict(feats)


def prefix_lengths(n: int) -> list[int]:
    """The error curve's transition counts: n/8, n/4, n/2, n (at least 2, distinct)."""
    return sorted({max(2, n // d) for d in (8, 4, 2)} | {n})


def listen_estimate(
    states: np.ndarray,
    modes: np.ndarray,
    confusion_: adversary.Confusion,
    P: np.ndarray,
    policy: np.ndarray,
) -> tuple[adversary.Estimate, adversary.ErrorReport]:
    """EM of (mu, P) from the observed (x~_k, u~_k) with the confusion known, and its error."""
    U, X = P.shape[0], P.shape[1]
    est = adversary.estimate_em(adversary.Trajectory(states, modes), X, U, confusion_)
    err = adversary.estimation_error(est, adversary.TrueModel(P, policy), "uniform")
    return est, err


def error_curve(
    states: np.ndarray,
    modes: np.ndarray,
    conf: adversary.Confusion,
    label_states: np.ndarray,
    label_actions: np.ndarray,
    P: np.ndarray,
    policy: np.ndarray,
) -> dict[str, list]:
    """The listener's (EM on its observed ``states``, ``modes`` through ``conf``) and the
    label adversary's summed TV errors of mu and P at :func:`prefix_lengths` epochs."""
    keys = ("n", "listener_tv_policy", "listener_tv_P", "label_tv_policy", "label_tv_P")
    curve: dict[str, list] = {k: [] for k in keys}
    for n in prefix_lengths(len(modes) - 1):
        _, e = listen_estimate(states[: n + 1], modes[: n + 1], conf, P, policy)
        lab = adversary_view(label_states[: n + 1], label_actions[: n + 1], P, policy)
        curve["n"].append(n)
        curve["listener_tv_policy"].append(e.policy.tv_sum)
        curve["listener_tv_P"].append(e.P.tv_sum)
        curve["label_tv_policy"].append(lab.error.policy.tv_sum)
        curve["label_tv_P"].append(lab.error.P.tv_sum)
    return curve


def listen(
    training: ListenerTraining,
    items: list[tuple[Any, EpochIntercepts]],
    label_states: np.ndarray,
    label_actions: np.ndarray,
    P: np.ndarray,
    policy: np.ndarray,
) -> dict:
    """Step 2 of the module doc: the summary block ``listening_adversary``."""
    U = P.shape[0]
    states, modes = observed_sequence(training, items)
    true_modes = np.array([rec.action for rec, _ in items])
    true_states = np.asarray(label_states)[: len(items)]
    conf = training.confusion()
    est, err = listen_estimate(states, modes, conf, P, policy)
    curve = error_curve(states, modes, conf, label_states, label_actions, P, policy)
    return {
        "training": training.to_dict(),
        "n_epochs": len(items),
        "intercept_fraction": float(np.mean([ic.intercepted for _, ic in items])),
        "classified_accuracy": float(np.mean(modes == true_modes)),
        "not_intercepted_fraction": float(np.mean(modes == U)),
        "state_accuracy": float(np.mean(states == true_states)),
        "estimate": {"policy": est.policy, "P": est.P, "info": est.info},
        "error": {"tv_policy": err.policy.tv_sum, "tv_P": err.P.tv_sum},
        "error_curve": curve,
    }


def listener_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(training, listening) generators, both from the run's ``listener`` stream."""
    ss = np.random.SeedSequence(int(seed)).spawn(len(LISTENER_STREAMS))[-1]
    return tuple(np.random.default_rng(s) for s in ss.spawn(2))  # type: ignore[return-value]


class RunListener:
    """The listening adversary inside ``mfrsim run``: :meth:`attach` before the closed loop
    (the receiver then intercepts every closed-loop epoch, logged to
    /adversary/intercepts), :meth:`finish` after it (training, EM, the other two topics;
    returns the summary block)."""

    def __init__(self, engine, recorder) -> None:
        from sim.intercept.topics import intercepts_message

        self.engine, self.recorder = engine, recorder
        self.train_rng, listen_rng = listener_rngs(engine.scenario.seed)

        def log(rec, ic) -> None:
            if recorder is not None:
                recorder.write(
                    "/adversary/intercepts", intercepts_message(rec.k, ic), time_s=rec.result.t_s
                )

        self.observer = InterceptObserver(
            make_interceptor(engine), listen_rng, ("closed_loop",), on_epoch=log
        )
        engine.observers = (*engine.observers, self.observer)

    @classmethod
    def attach(cls, engine, recorder) -> RunListener | None:
        """A listener on ``engine`` when its scenario's receiver is enabled, else None."""
        if not engine.scenario.adversary.receiver.enabled:
            return None
        return cls(engine, recorder)

    def finish(
        self, engine_kwargs: dict, emp, label_states, label_actions, policy, *, t_s: float
    ) -> dict:
        from sim.intercept.topics import classified_messages, listener_message

        items = self.observer.items
        training = train_listener(
            self.engine.scenario, engine_kwargs, emp.bin_map, emp.n_states, self.train_rng
        )
        block = listen(training, items, label_states, label_actions, emp.P, policy)
        if self.recorder is not None:
            states, modes = observed_sequence(training, items)
            views = [epoch_view(it) for it in items]
            msgs = classified_messages(items, states, modes, views)
            for (rec, _), msg in zip(items, msgs, strict=True):
                self.recorder.write("/adversary/classified", msg, time_s=rec.result.t_s)
            self.recorder.write("/adversary/listener", listener_message(block), time_s=t_s)
        return block
