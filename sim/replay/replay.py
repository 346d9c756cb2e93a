r"""``mfrsim replay``: rebuild a run from its MCAP alone and measure the adversary (DESIGN §6-§7).

From the file (complete or truncated; :mod:`sim.replay.tables`), with no scenario file and no
network:

1. the **span** recovered: simulation time of the last message, messages per topic, bytes;
2. the **state-action trajectory** of every phase (/control/epoch), the detections and
   tracks in the platform frame;
3. the **empirical MDP**: the logged /control/mdp (P, credible intervals, c, counts),
   checked against the counts rebuilt from the exploration epochs; if it was not
   recovered, re-estimated from the recovered exploration epochs with
   :func:`sim.analysis.plans.estimate_mdp` and the scenario metadata's prior and chi;
   the Markov-order G test recomputed from the epochs;
4. the **Fisher information** of each logged plan (/control/plan): log det F in every
   form of ``control.FISHER_FORMS`` (eq:detFIM, the exact A form and the structured
   blocks of control.fisher) on the logged occupation and the logged P, against the
   logged values;
5. the **adversary**: it observes the closed-loop y_k = (x_k, u_k) (x_k the reachable
   state of the SINR bin, as in `mfrsim run`) and estimates the plan and P by the count
   MLE (eq:MLE) and the Dirichlet posterior (``adversary.dirichlet_prior``); errors
   (total variation summed over rows, unvisited rows scored "uniform" and "exclude")
   against the radar's own model: the empirical P and the logged masked plan;
6. the adversary's **error against N**: on the first N observed epochs (one realisation),
   and by Monte Carlo (:func:`adversary.error_curve`, the MLE on chains drawn from the
   empirical MDP under the masked plan) with the Cramér-Rao prediction (eq:CRB);
7. a **check against the run's own summary** (/run/summary) where it was recovered;
8. the **listening adversary** where the run had one (:mod:`sim.intercept.replay`: the
   classification and the EM estimate recomputed from the file, docs/intercept.md);
9. **tracks against truth** (/truth/targets, /tracking/tracks): per epoch OSPA and GOSPA
   with its localisation / missed / false parts of the confirmed tracks against the true
   targets in the ground plane (:func:`sim.analysis.truth.score_tracks`, the run's own
   step); skipped, with the reason in ``missing``, for a log without truth.

:func:`replay_log` returns a :class:`ReplayResult`; its ``summary`` holds results only (no
times, no paths) and depends only on the file's content and the settings, so one file
gives one byte-identical ``replay.json`` (:func:`write_summary`). Everything the file did
not hold is listed in ``summary["missing"]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import adversary
from sim.analysis.closed_loop import occupation
from sim.analysis.truth import (
    OSPA_CUTOFF_M,
    OSPA_ORDER,
    GroundHistory,
    TruthScoring,
    check_ospa_settings,
    score_tracks,
)
from sim.errors import ReplayError
from sim.intercept.replay import replay_listener
from sim.jsonio import to_json, write_json
from sim.log.reader import RunLog
from sim.replay.adversary import adversary_estimates, error_vs_n, noisy_adversary
from sim.replay.analyses import (
    check_run_summary,
    empirical,
    markov,
    phase_info,
    phase_states,
    phase_transitions,
    plans_of,
    run_state,
    source,
)
from sim.replay.malformed import drop_malformed
from sim.replay.tables import (
    PHASES,
    SceneTable,
    Span,
    open_run_log,
    read_run,
)
from sim.scenario.model import AdversarySection

#: version 2: log det F under control.FISHER_FORMS' names (unchanged), NaN is null;
#: version 3: "truth_scoring" (OSPA/GOSPA of the tracks against /truth/targets)
REPLAY_VERSION = 3


@dataclass(frozen=True)
class ReplaySettings:
    """Settings of a replay (keyword-only in :func:`replay_log`).

    sample_sizes : adversary sample sizes N (epochs) for the error curves; None takes the
        scenario metadata's ``adversary.sample_sizes`` (or the scenario default).
    n_trials : Monte Carlo runs per N; None takes ``adversary.n_trials``; 0 skips the
        Monte Carlo (the observed-prefix errors are still computed).
    seed : seed of the Monte Carlo; None takes the run's seed (0 if not logged).
    min_pair_visits : for re-estimating the empirical MDP when /control/mdp was not
        recovered (`mfrsim run`'s default 50; not logged by the run).
    bayes_level : credible level of the adversary's Bayesian intervals.
    sinr_noise_db, action_confusion : the misreading adversary (:mod:`sim.replay.observe`);
        None takes the scenario metadata's ``adversary`` values (0 = reads exactly).
    ospa_cutoff_m, ospa_order : cut-off c (m, default
        :data:`sim.analysis.truth.OSPA_CUTOFF_M` = 2 km) and order p (default 2) of the
        OSPA/GOSPA scoring of the tracks against truth.
    """

    sample_sizes: tuple[int, ...] | None = None
    n_trials: int | None = None
    seed: int | None = None
    min_pair_visits: int = 50
    bayes_level: float = 0.95
    sinr_noise_db: float | None = None
    action_confusion: float | None = None
    ospa_cutoff_m: float = OSPA_CUTOFF_M
    ospa_order: float = OSPA_ORDER

    def __post_init__(self) -> None:
        try:
            check_ospa_settings(self.ospa_cutoff_m, self.ospa_order)
        except ValueError as exc:
            raise ValueError(f"ReplaySettings: {exc}") from None
        if self.sinr_noise_db is not None and not (0.0 <= self.sinr_noise_db < math.inf):
            raise ValueError(
                f"ReplaySettings: sinr_noise_db {self.sinr_noise_db!r} must be a finite number >= 0"
            )
        if self.action_confusion is not None and not 0.0 <= self.action_confusion <= 1.0:
            raise ValueError(
                f"ReplaySettings: action_confusion {self.action_confusion!r} must be in [0, 1]"
            )
        if self.sample_sizes is not None:
            s = tuple(int(n) for n in self.sample_sizes)
            if not s or min(s) < 1 or any(np.diff(s) <= 0):
                raise ValueError(
                    f"ReplaySettings: sample_sizes {list(self.sample_sizes)!r} "
                    "must be strictly increasing integers >= 1"
                )
            object.__setattr__(self, "sample_sizes", s)
        if self.n_trials is not None and (
            isinstance(self.n_trials, bool)
            or int(self.n_trials) != self.n_trials
            or self.n_trials < 0
        ):
            raise ValueError(f"ReplaySettings: n_trials {self.n_trials!r} must be an int >= 0")
        if int(self.min_pair_visits) != self.min_pair_visits or self.min_pair_visits < 1:
            raise ValueError(
                f"ReplaySettings: min_pair_visits {self.min_pair_visits!r} must be an int >= 1"
            )
        if not 0.0 < self.bayes_level < 1.0:
            raise ValueError(f"ReplaySettings: bayes_level {self.bayes_level!r} must be in (0, 1)")


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What :func:`replay_log` rebuilt.

    summary : JSON-ready dict (results only); span : :class:`Span`
    epochs : {phase: columns} (:func:`sim.replay.tables.epoch_table`); scene : SceneTable
    mdp : {"P", "P_lower", "P_upper", "counts", "cost", "bins", "bin_map"} arrays or None
    plans : {kind: {"policy" (X, U), "occupation" (X, U), ...}}
    trajectory : the adversary's Trajectory (closed loop) or None
    estimates : {"mle": Estimate, "bayes": Estimate}; curves : {component: ErrorCurve}
    observed_error : {"n": (K,), "policy": (K,), "P": (K,)} prefix TV sums ("uniform")
    ground : truth and tracks per epoch in the ground plane (None without /truth/targets);
    scoring : their OSPA/GOSPA per epoch (None without truth)
    """

    summary: dict[str, Any]
    span: Span
    epochs: dict[str, dict[str, np.ndarray]]
    scene: SceneTable
    action_labels: tuple[str, ...]
    mdp: dict[str, np.ndarray] | None
    plans: dict[str, dict[str, Any]]
    trajectory: adversary.Trajectory | None
    estimates: dict[str, adversary.Estimate] = field(default_factory=dict)
    curves: dict[str, adversary.ErrorCurve] = field(default_factory=dict)
    observed_error: dict[str, np.ndarray] | None = None
    ground: GroundHistory | None = None
    scoring: TruthScoring | None = None


def replay_file(path: str | Path, **settings: Any) -> ReplayResult:
    """Open ``path`` (:func:`sim.replay.tables.open_run_log`) and :func:`replay_log` it."""
    return replay_log(open_run_log(path), **settings)


#: what a message of an unexpected layout raises deep in the tables and analyses
_LAYOUT_ERRORS = (KeyError, TypeError, ValueError, IndexError, AttributeError, ArithmeticError)


def replay_log(log: RunLog, **settings: Any) -> ReplayResult:
    """Rebuild the run in ``log`` and measure the adversary (module docstring).

    settings : the fields of :class:`ReplaySettings` (keyword-only). Messages that do not
    fit replay's tables are dropped (:func:`sim.replay.tables.drop_malformed`, reported as
    a loss) and the replay redone; a log that still does not fit raises
    :class:`ReplayError` naming the error.
    """
    cfg = ReplaySettings(**settings)
    try:
        return _replay(log, cfg)
    except _LAYOUT_ERRORS as first:
        cleaned = drop_malformed(log)
        if not cleaned.recovery.malformed_per_topic:
            raise ReplayError(
                "replay: the log's messages do not fit replay's tables although they match "
                f"their schemas ({type(first).__name__}: {first}); the log may be malformed"
            ) from None
        try:
            return _replay(cleaned, cfg)
        except _LAYOUT_ERRORS as exc:
            raise ReplayError(
                "replay: after skipping the messages that break their schemas ("
                + ", ".join(f"{t} {n}" for t, n in cleaned.recovery.malformed_per_topic.items())
                + f"), the log still does not fit replay's tables ({type(exc).__name__}: {exc})"
            ) from None


def _replay(log: RunLog, cfg: ReplaySettings) -> ReplayResult:
    run = read_run(log)
    span, epochs, scn, labels = run.span, run.epochs, run.scenario, run.action_labels
    missing: list[str] = []
    if scn is None:
        missing.append(
            f"scenario metadata ({run.scenario_note}): defaults used for the "
            "adversary's sample sizes, trials and prior; tracks left in the "
            "global frame"
        )
    adv_cfg = scn.adversary if scn is not None else AdversarySection()
    if not any(epochs[ph]["epoch"].size for ph in PHASES):
        missing.append("/control/epoch: no epoch recovered")
    U = len(labels)
    mdp, mdp_info = empirical(run, cfg, missing)
    markov_info = markov(run, mdp)
    plans, plans_info = plans_of(run, mdp, missing)

    traj = None
    estimates: dict[str, adversary.Estimate] = {}
    adv_info: dict[str, Any] = {"available": False}
    closed: dict[str, Any] = {"n_epochs": int(epochs["closed_loop"]["epoch"].size)}
    cl = epochs["closed_loop"]
    masked = plans.get("masked")
    if mdp is None or cl["epoch"].size == 0:
        adv_info["reason"] = (
            "no empirical MDP (states of the closed loop unknown)"
            if mdp is None
            else "no closed-loop epoch recovered"
        )
        missing.append(f"adversary: {adv_info['reason']}")
    else:
        tr = phase_transitions(cl, last_action="repeat")
        bins_seq, acts = tr.bins, tr.actions
        states = phase_states(run, "closed_loop", tr, mdp)
        traj = adversary.Trajectory(states, acts)
        X = mdp["P"].shape[1]
        closed.update(
            occupation=occupation(states, acts, X, U),
            cost=float(np.mean(tr.costs(mdp["chi"]))),
            states=states,
            actions=acts,
            t_first_s=float(cl["t_s"][0]),
            t_last_s=float(cl["t_s"][-1]),
        )
        estimates, adv_info = adversary_estimates(run, traj, mdp, masked, adv_cfg, cfg, X, U)
        noisy, noisy_est = noisy_adversary(run, bins_seq, traj, mdp, masked, adv_cfg, cfg, X, U)
        adv_info["misreading"] = noisy
        estimates.update(noisy_est)
    curves, observed, curve_info = error_vs_n(run, traj, mdp, masked, adv_cfg, cfg, missing)
    ground, scoring, truth_info = truth_scoring(log, epochs, cfg, missing)

    summary: dict[str, Any] = {
        "replay_version": REPLAY_VERSION,
        "source": source(run),
        "complete": span.complete,
        "holds_up_to_s": span.last_time_s,
        "span": span.to_dict(),
        "epochs": {ph: phase_info(epochs[ph]) for ph in PHASES},
        "action_labels": list(labels),
        "state_grid": (
            None
            if scn is None
            else {
                "n_bins": scn.control.n_states,
                "lo_db": scn.control.sinr_min_db,
                "hi_db": scn.control.sinr_max_db,
            }
        ),
        "series": {
            ph: {
                "t_s": epochs[ph]["t_s"],
                "sinr_db": epochs[ph]["sinr_db"],
                "state": epochs[ph]["state"],
                "action": epochs[ph]["action"],
            }
            for ph in PHASES
        },
        "empirical_mdp": mdp_info,
        "markov_test": markov_info,
        # the state the radar and the adversary used (None: the SINR bin alone)
        "state": run_state(run),
        "plans": plans_info,
        "closed_loop": closed,
        "adversary": adv_info,
        "error_vs_n": curve_info,
        "scene": run.scene.to_dict(),
        "truth_scoring": truth_info,
    }
    listening = None
    if traj is not None and masked is not None:
        listening = replay_listener(
            log, cl["epoch"], traj.states, traj.actions, mdp["P"], masked["policy"], labels
        )
    if listening is not None:  # only for a run with [adversary.receiver] (docs/intercept.md)
        summary["listening_adversary"] = listening
    summary["run_summary_check"] = check_run_summary(run, summary)
    if not summary["run_summary_check"]["available"]:
        missing.append(
            "/run/summary (the run's own numbers) was not recovered: nothing to "
            "check the replay against"
        )
    summary["missing"] = missing
    summary = to_json(summary)
    return ReplayResult(
        summary=summary,
        span=span,
        epochs=epochs,
        scene=run.scene,
        action_labels=labels,
        mdp=mdp,
        plans=plans,
        trajectory=traj,
        estimates=estimates,
        curves=curves,
        observed_error=observed,
        ground=ground,
        scoring=scoring,
    )


def truth_scoring(log: RunLog, epochs, cfg: ReplaySettings, missing: list[str]):
    """(ground history, scoring, JSON info) of the log's truth and tracks; (None, None,
    {"available": False, "reason": ...}) for a log without them (the reason also goes
    into ``missing``)."""
    truth = log.records("/truth/targets")
    reason = None
    if not truth:
        reason = (
            "no /truth/targets message (a log written before truth was logged, or "
            "run.log_topics left it out)"
        )
    elif not log.records("/tracking/tracks"):
        reason = "no /tracking/tracks message"
    ground = None
    if reason is None:
        phases = {int(k): ph for ph in PHASES for k in epochs[ph]["epoch"]}
        ground = GroundHistory.from_messages(truth, log.records("/tracking/tracks"), phases)
        if ground.n_epochs == 0:
            reason = "no epoch has both /truth/targets and /tracking/tracks"
    if reason is not None:
        missing.append(f"truth scoring (OSPA/GOSPA) skipped: {reason}")
        return None, None, {"available": False, "reason": reason}
    sc = score_tracks(ground, cutoff_m=cfg.ospa_cutoff_m, order=cfg.ospa_order)
    info = sc.to_dict()
    info["position_covariance"] = "full" if ground.cov_full else "diagonal only (older log)"
    return ground, sc, info


def write_summary(result: ReplayResult, out_dir: str | Path) -> Path:
    """Write ``replay.json`` (sorted keys; same file and settings -> same bytes)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return write_json(out / "replay.json", result.summary)


__all__ = [
    "ReplayError",
    "ReplayResult",
    "ReplaySettings",
    "replay_file",
    "replay_log",
    "write_summary",
]
