r"""``mfrsim run``: a scenario through all three timescales, end to end (DESIGN §2, §5, §7).

Pipeline of :func:`run_scenario`:

1. warm-up epochs (actions in turn) populate the track table and give x_0;
2. **exploration** (:func:`sim.analysis.explore.explore`) collects (x_k, u_k, x_{k+1}, cost_k);
3. the **empirical MDP** (:func:`sim.analysis.plans.estimate_mdp`): reachable states,
   Dirichlet-posterior P_ij(u) with credible intervals, c(i,u) = C_rho(rho) C_u, counts;
   the Markov-order test; whether the fine and coarse modes' P differ beyond their
   intervals;
4. the **plans** (:func:`sim.analysis.plans.scenario_plans`): unmasked (eq:LPPrim) and
   masked (the budgeted eq:ECCMLog1 of ``[control.masking]`` in ``control.fisher_form``),
   log det F in every form, and the masked plan's sensitivity to the Dirichlet prior;
5. **predicted** closed-loop behaviour (:mod:`sim.analysis.closed_loop`): for posterior
   draws of (P, c), a Markov chain of the
   closed-loop length under the masked plan gives the predictive law of the realised
   occupation, average cost and the adversary's errors (both the parameter and the
   finite-sample spread); equal-tailed intervals at ``level``;
6. the **closed loop** under the masked plan while the adversary watches (count MLE of the
   plan and of P from the observed (x_k, u_k)), and whether the realised numbers fall
   inside the predicted intervals.

Every epoch, dwell, detection, track table, the MDP (with counts), both plans, the
adversary's estimate and the summary go to ``run.mcap``; ``summary.json`` holds results
only (no times, no paths), so one seed gives one byte-identical file.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import control
import tracking
from sim.analysis.checks import interval_warnings
from sim.analysis.closed_loop import compare_realised, predict_closed_loop, trajectory_stats
from sim.analysis.explore import Transitions, explore
from sim.analysis.plans import action_effect, analyse_exploration
from sim.analysis.plots import plot_ground, plot_run
from sim.analysis.stap_plots import write_stap
from sim.analysis.truth import GroundHistory, score_tracks
from sim.engine import Engine, EpochRecord, resolve_background
from sim.engine.engine import FIDELITY
from sim.intercept.listener import RunListener
from sim.intercept.topics import LISTENER_TOPICS
from sim.jsonio import to_json, write_json
from sim.log.foxglove_topics import CompanionLogger
from sim.log.layout import write_layout
from sim.log.reader import load_log
from sim.log.recorder import Recorder
from sim.log.run_topics import (
    EpochLogger,
    TopicSelection,
    run_registry,
    write_estimate,
    write_mdp,
)
from sim.scenario.io import scenario_to_toml

#: version 3: log det F under the names of control.FISHER_FORMS (unchanged), the masked
#: plan's info says whether it converged, NaN is null (sim.jsonio); version 4: "settings"
#: (the resolved settings that ran), "warnings" (sim.analysis.checks), fidelity "fast";
#: version 5: "state" (the MDP's state, sim.analysis.state) and series "state"
SUMMARY_VERSION = 5
READABLE_SUMMARY_VERSIONS = (2, 3, 4, 5)
Progress = Callable[[str, int], Callable[[], None]]
#: the engine's dwell physics -> the word of ``run.fidelity`` (the summary uses the latter)
SCENARIO_FIDELITY = {v: k for k, v in FIDELITY.items()}


class TimedTracker:
    """A tracker that adds the wall time of its ``step`` to ``seconds`` (console only)."""

    def __init__(self, tracker: tracking.Tracker) -> None:
        self.tracker, self.seconds = tracker, 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.tracker, name)

    def step(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.tracker.step(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0


@dataclass
class RunTimings:
    """Wall-clock seconds per layer (console / benchmark only; never in the summary)."""

    total_s: float = 0.0
    epochs_s: float = 0.0
    control_s: float = 0.0
    prediction_s: float = 0.0
    logging_s: float = 0.0
    tracking_s: float = 0.0
    n_epochs: int = 0
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RunSettings:
    """The settings of :func:`run_scenario` that are not scenario keys (logged as
    ``run_settings`` metadata, so that replay knows them)."""

    fidelity: str | None = None
    n_draws: int = 1000
    level: float = 0.99
    min_pair_visits: int = 50
    background: str | None = None

    def metadata(self, fidelity: str) -> dict[str, str]:
        return {
            "min_pair_visits": str(self.min_pair_visits),
            "n_draws": str(self.n_draws),
            "level": repr(float(self.level)),
            "background": str(self.background),
            "fidelity": str(fidelity),
        }


def scenario_as_run(scenario, background: str | None, epoch_options: dict[str, str] | None):
    """The scenario with an explicit background / epoch_options written into its [run]
    keys, so that the logged scenario replays as what ran."""
    opts = dict(epoch_options or {})
    as_run = dataclasses.replace(
        scenario.run,
        background_search="none" if background is None else background,
        track_maintenance=opts.get("track_maintenance", scenario.run.track_maintenance),
        state_task=opts.get("state_task", scenario.run.state_task),
    )
    return scenario if as_run == scenario.run else scenario.replace(run=as_run)


def run_scenario(
    scenario,
    out_dir: str | Path | None,
    *,
    log: bool | None = None,
    plots: bool | None = None,
    validate: bool = False,
    progress: Progress | None = None,
    scenario_toml: str | None = None,
    fidelity: str | None = None,
    n_draws: int = 1000,
    level: float = 0.99,
    min_pair_visits: int | None = None,
    background: str | None = "auto",
    epoch_options: dict[str, str] | None = None,
) -> tuple[dict[str, Any], RunTimings]:
    """Run the whole pipeline (module doc); returns (summary, timings).

    out_dir : where run.mcap, summary.json and the plots go (None: write nothing).
    min_pair_visits : override ``run.min_pair_visits`` (None: the scenario's).
    log, plots : override ``run.log`` / ``run.plots``. validate : check every message
    against its schema while writing. progress(phase, n) -> tick callable (progress bars).
    background : a scan action run as a background search raster in every epoch
        (:class:`sim.engine.epoch.EpochConfig`), None for none (needs ``run.track_maintenance =
        "action"``), or "auto": the scenario's ``run.background_search`` (the default;
        docs/engine.md says why). The logged scenario records what ran.
    epoch_options : extra :class:`sim.engine.epoch.EpochConfig` settings (``state_task``,
        ``track_maintenance``; docs/engine.md reports what they change), None for none.
    """
    background = resolve_background(scenario, background)
    scenario = scenario_as_run(scenario, background, epoch_options)
    if min_pair_visits is None:
        min_pair_visits = scenario.run.min_pair_visits
    settings = RunSettings(fidelity, n_draws, level, min_pair_visits, background)
    t_start = time.perf_counter()
    tm = RunTimings()
    rc = scenario.run
    log = rc.log if log is None else log
    plots = rc.plots if plots is None else plots
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        if log:
            write_layout(out / "layout.json")
    recorder = None
    if out is not None and log:
        recorder = TopicSelection(
            Recorder(
                out / "run.mcap",
                registry=run_registry(),
                scenario_toml=scenario_toml or scenario_to_toml(scenario),
                seed=scenario.seed,
                chunk_size_bytes=rc.log_chunk_size_bytes,
                compression=rc.log_compression,
                validate=validate,
                flush_interval_s=None,
                flush_every_messages=None,  # flushed every log_flush_every_epochs epochs
                metadata={
                    "run_settings": settings.metadata(
                        fidelity if fidelity is not None else rc.fidelity
                    )
                },
            ),
            rc.log_topics,
        )
    try:
        if recorder is not None:
            recorder.open()
        summary, ground = _pipeline(scenario, recorder, tm, progress, settings, epoch_options)
    except BaseException as exc:
        if recorder is not None:
            status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "error"
            recorder.close(status, f"{type(exc).__name__}: {exc}")
        raise
    if recorder is not None:
        recorder.close("complete")
    if out is not None:
        write_json(out / "summary.json", summary)
        if plots:
            plot_run(summary, out)
            plot_ground(ground, out)
            write_stap(scenario, out)  # sim.analysis.stap_plots: the first target's ring
    tm.total_s = time.perf_counter() - t_start
    return summary, tm


def written_topics(recorder, scn) -> list[str]:
    """The topics the run writes: the selection, less the listener's when the receiver is
    off (docs/intercept.md)."""
    if recorder is None:
        return []
    on = scn.adversary.receiver.enabled
    return sorted(t for t in recorder.topics if on or t not in LISTENER_TOPICS)


def _ticker(progress: Progress | None, name: str, n: int):
    return progress(name, n) if progress is not None else None


def _pipeline(
    scn,
    recorder: Recorder | None,
    tm: RunTimings,
    progress: Progress | None,
    settings: RunSettings,
    epoch_options: dict[str, str] | None,
) -> dict[str, Any]:
    tracker = TimedTracker(tracking.Tracker())
    labels = tuple(scn.control.actions)
    lg = EpochLogger(recorder, labels)
    fox = CompanionLogger(recorder, scn, labels)
    records: dict[str, list[EpochRecord]] = {"warmup": [], "exploration": [], "closed_loop": []}

    def keep(r: EpochRecord) -> None:
        records[r.phase].append(r)
        if recorder is not None and (r.k + 1) % scn.run.log_flush_every_epochs == 0:
            recorder.flush()  # a killed run loses at most these epochs

    eng = Engine(
        scn,
        observers=(lg, fox, keep),
        tracker=tracker,
        fidelity=settings.fidelity,
        background=settings.background,
        epoch_options=epoch_options,
    )
    fox.attach(eng)
    fox.log(0.0, "info", f"mfrsim run: scenario {scn.name!r}, seed {scn.seed}", "run")
    U = eng.n_actions
    t0 = time.perf_counter()
    explore(
        eng,
        warmup_tick=_ticker(progress, "warm-up", 2 * U),
        tick=_ticker(progress, "exploration", scn.run.exploration_epochs),
    )
    tm.epochs_s += time.perf_counter() - t0

    t0 = time.perf_counter()
    c = scn.control
    step = _ticker(progress, "MDP, plans, prediction", 5) or (lambda: None)
    tr = Transitions.from_records(records["exploration"], prev=records["warmup"][-2:])
    a = analyse_exploration(
        tr,
        c,
        scn.seed,
        level=settings.level,
        min_pair_visits=settings.min_pair_visits,
        tick=step,
        state_design=True,
    )
    smap = a.state
    emp, tests, plans, lds, sens = a.emp, a.tests, a.plans, a.logdets, a.prior_sensitivity
    masked, masking, warnings = plans["masked"], a.masking, list(a.warnings)
    tm.control_s += time.perf_counter() - t0
    fox.log_analysis(records["exploration"][-1].t_s, plans, tests, warnings)
    if recorder is not None:
        write_mdp(
            recorder,
            epoch=eng.k,
            t_s=records["exploration"][-1].t_s,
            emp=emp,
            tests=tests,
            plans=plans,
            logdets=lds,
        )

    t0 = time.perf_counter()
    n_cl = scn.run.closed_loop_epochs
    pred, draws = predict_closed_loop(
        emp,
        masked.policy,
        n_cl,
        eng.rng["adversary"],
        n_draws=settings.n_draws,
        level=settings.level,
    )
    step()
    tm.prediction_s += time.perf_counter() - t0
    fox.watch_adversary(emp.bin_map, emp.P, masked.policy)
    t0 = time.perf_counter()
    listener = RunListener.attach(eng, recorder)
    eng.closed_loop(
        masked.policy,
        emp.bin_map,
        n_cl,
        progress=_ticker(progress, "closed loop", n_cl),
        state_of=smap.state_after,
    )
    tm.epochs_s += time.perf_counter() - t0

    cl = records["closed_loop"]
    tr_cl = Transitions.from_records(cl, last_action="repeat", prev=records["exploration"][-2:])
    s_cl, a_cl, cost_cl = smap.states(tr_cl.bins, tr_cl.raw), tr_cl.actions, tr_cl.costs(c.chi_db)
    t0 = time.perf_counter()
    real, view = trajectory_stats(s_cl, a_cl, cost_cl, emp.P, masked.policy)
    tm.control_s += time.perf_counter() - t0
    t_end = cl[-1].t_s
    if recorder is not None:
        write_estimate(
            recorder,
            epoch=eng.k - 1,
            t_s=t_end,
            view=view,
            tv_policy=real.tv_policy,
            tv_P=real.tv_P,
        )
    fox.finish_adversary(eng.k - 1, t_end, cl[-1].next_bin)
    realised, inside = compare_realised(real, pred, draws)
    ground = GroundHistory.from_records([r for ph in records.values() for r in ph])
    scoring = score_tracks(ground)
    new_warnings = interval_warnings(inside, realised, pred)
    fox.log_analysis(t_end, {}, {}, new_warnings)
    warnings += new_warnings
    tm.logging_s = lg.seconds + fox.seconds
    tm.tracking_s = tracker.seconds
    tm.n_epochs = eng.k
    tm.extra = {"cache_hits": eng.physics.cache_hits, "cache_misses": eng.physics.cache_misses}
    summary = to_json(
        {
            "summary_version": SUMMARY_VERSION,
            "scenario": scn.name,
            "seed": scn.seed,
            "fidelity": SCENARIO_FIDELITY[eng.epoch_config.fidelity],
            "settings": {
                "control": {
                    "model": c.model,
                    "cost": c.cost,
                    "chi_db": c.chi_db,
                    "prior": c.prior_alpha,
                    "state": {"select": c.state.select, "features": list(c.state.features)},
                    "masking": masking.resolved(),
                },
                "run": {
                    "exploration": scn.run.exploration,
                    "log_topics": written_topics(recorder, scn),
                    "n_draws": settings.n_draws,
                    "level": settings.level,
                    "min_pair_visits": settings.min_pair_visits,
                },
            },
            "warnings": [w.to_dict() for w in warnings],
            "background_search": settings.background,
            "epoch": {
                "state_task": eng.epoch_config.state_task,
                "track_maintenance": eng.epoch_config.track_maintenance,
            },
            "n_epochs": {ph: len(records[ph]) for ph in records},
            "state_grid": {
                "n_bins": eng.grid.n_bins,
                "lo_db": eng.grid.lo_db,
                "hi_db": eng.grid.hi_db,
            },
            "action_labels": list(eng.action_labels),
            "empirical_mdp": emp.to_dict(),
            "min_pair_count": int(emp.pair_counts.min()),
            "min_pair_visits": settings.min_pair_visits,
            "state": {
                **smap.to_dict(),
                # the support-aware prior against the symmetric one, by blocked-CV log score
                # on the exploration (docs/state.md); the MDP uses [control]'s symmetric prior
                "prior_comparison": (
                    control.compare_priors(
                        smap.states(tr.bins, tr.raw), tr.actions, emp.n_states, emp.n_actions
                    ).to_dict()
                    if emp.n_states >= 2  # one state: every prior gives P = 1
                    else None
                ),
            },
            "markov_test": tests["order"].to_dict(),
            "markov_test_previous_action": tests["previous_action"].to_dict(),
            "action_effect": action_effect(emp),
            "plans": {
                k: {
                    "policy": v.policy,
                    "occupation": v.pi,
                    "cost": v.cost,
                    "logdet": lds[k],
                    "info": v.info,
                }
                for k, v in plans.items()
            },
            "prior_sensitivity": sens,
            "predicted": pred,
            "realised": realised,
            "inside_predicted": inside,
            "adversary_estimate": {
                "policy": view.estimate.policy,
                "P": view.estimate.P,
                "n_samples": view.n_samples,
            },
            "truth_scoring": {
                "cutoff_m": scoring.cutoff_m,
                "order": scoring.order,
                "stats": scoring.stats(),
            },
            "series": {
                "sinr_db": {ph: [float(r.sinr_db) for r in records[ph]] for ph in records},
                "action": {ph: [int(r.action) for r in records[ph]] for ph in records},
                # x_0..x_n of the MDP's states (the radar's and the adversary's)
                "state": {
                    "exploration": smap.states(tr.bins, tr.raw).tolist(),
                    "closed_loop": s_cl.tolist(),
                },
            },
        }
    )
    if listener is not None:
        engine_kwargs = {
            "fidelity": settings.fidelity,
            "background": settings.background,
            "epoch_options": epoch_options,
        }
        summary["listening_adversary"] = to_json(
            listener.finish(engine_kwargs, emp, s_cl, a_cl, masked.policy, t_s=t_end)
        )
    if recorder is not None:
        recorder.write("/run/summary", {"summary": summary}, time_s=t_end)
    return summary, ground


# ------------------------------------------------------------------------------ results API
@dataclass
class RunResults:
    """A finished run for notebook analysis: ``summary`` (dict) and ``log`` (RunLog).

    Arrays: :attr:`P` (U, X, X), :attr:`counts`, :attr:`cost` (X, U), :meth:`policy`.
    """

    path: Path
    summary: dict

    @property
    def log(self):
        """The MCAP log, decoded (:func:`sim.load_log`)."""
        return load_log(self.path / "run.mcap")

    @property
    def P(self) -> np.ndarray:
        return np.array(self.summary["empirical_mdp"]["P"])

    @property
    def counts(self) -> np.ndarray:
        return np.array(self.summary["empirical_mdp"]["counts"])

    @property
    def cost(self) -> np.ndarray:
        return np.array(self.summary["empirical_mdp"]["cost"])

    def policy(self, kind: str = "masked") -> np.ndarray:
        return np.array(self.summary["plans"][kind]["policy"])

    def sinr_series(self, phase: str = "exploration") -> np.ndarray:
        return np.array(self.summary["series"]["sinr_db"][phase])


def load_run(path: str | Path) -> RunResults:
    """Load ``DIR/summary.json`` of a run (the log is read lazily from ``DIR/run.mcap``)."""
    p = Path(path)
    f = p / "summary.json"
    if not f.is_file():
        raise FileNotFoundError(f"load_run: {f} does not exist (not a run directory?)")
    summary = json.loads(f.read_text())
    if summary.get("summary_version") not in READABLE_SUMMARY_VERSIONS:
        raise ValueError(
            f"load_run: {f} has summary_version "
            f"{summary.get('summary_version')!r}, expected one of "
            f"{list(READABLE_SUMMARY_VERSIONS)}"
        )
    return RunResults(p, summary)
