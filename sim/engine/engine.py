r"""The multi-timescale engine (DESIGN §2): scene + physics + tracker + decision epochs.

:class:`Engine` is built from a :class:`sim.Scenario`. Its randomness comes from one seed,
:func:`sim.analysis.seeds.streams`: one generator each for the scene, the physics
(fluctuations, training data, noise, false alarms), the policy (exploration and the
closed-loop plan draws), the adversary and the posterior (the last two for the analysis
that follows the epochs; the engine never draws from them). One verb per phase:

* :meth:`Engine.explore` — every action tried in every visited state: round robin over
  the actions separately in each SINR bin (scenario ``run.exploration = "round_robin"``) or
  uniformly at random (``"uniform"``), or balanced in each cell (SINR bin, previous action)
  (``"balanced"``);
* :meth:`Engine.closed_loop` — actions drawn from a plan mu(u|i) on the empirical MDP's
  states.

``background`` names a scan action run as a background search raster in every epoch
(:mod:`sim.engine.epoch`), None for none; the default ``"scenario"`` (or ``"auto"``) takes the
scenario's ``run.background_search``. ``state_task`` and
``track_maintenance`` come from the scenario's ``[run]`` section; ``epoch_options`` overrides
them (:class:`sim.engine.epoch.EpochConfig`). :meth:`Engine.step` returns the epoch's
:class:`EpochRecord`, which carries the full :class:`~sim.engine.epoch.EpochResult`, and
hands it to every observer passed in (``observers``: the recorder, progress); the engine
itself never touches files.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import control
import physical
import tracking
from sim.analysis.seeds import RUN_STREAMS, streams
from sim.engine.cpi_pool import resolve_workers
from sim.engine.dwell import DwellPhysics
from sim.engine.epoch import EpochRunner
from sim.engine.epoch_types import EpochConfig, EpochResult
from sim.engine.radar import ModeConfig, RadarConfig
from sim.engine.scene import MovingScene

#: fidelity names of ``run.fidelity`` -> the dwell physics of sim.engine.dwell
FIDELITY = {"fast": "cheap", "full_cpi": "full"}
#: scenario names of ``radar.processing.adaptive`` -> physical.process_window's
ADAPTIVE = {"low_rank": "low-rank", "smi": "smi", "loaded_smi": "loaded"}
#: generators spawned from the run seed, in this order (sim.analysis.seeds)
SUBSYSTEMS = RUN_STREAMS
#: the exploration's action rules (scenario run.exploration)
EXPLORATION_RULES = ("round_robin", "uniform", "balanced")


def radar_from_scenario(scn) -> tuple[RadarConfig, tuple[ModeConfig, ...]]:
    """The radar and the scenario's actions (in ``control.actions`` order)."""
    r = scn.radar
    n = r.array.n_elements
    p_max = max(scn.mode(a).peak_power_w for a in scn.control.actions)
    ref_mode = scn.mode(scn.control.actions[0])
    wave = dataclasses.replace(r.waveform.to_config(ref_mode), n_pulses=1, peak_power_w=p_max)
    cl = scn.environment.clutter
    ref = physical.Scene(
        array=r.array.to_config(),
        waveform=wave,
        platform=scn.platform.to_config(),
        clutter=cl.to_config() if cl.enabled else None,
        jammers=(),
    )
    radar = RadarConfig(
        scene=ref,
        training_cells=r.processing.training_cells,
        pfa=r.processing.pfa,
        n_range_bins=r.processing.n_range_bins,
        detector=r.processing.detector,
        adaptive=ADAPTIVE[r.processing.adaptive],
        rank_rule=r.processing.rank,
        fixed_rank=r.processing.fixed_rank,
        loading=r.processing.diagonal_loading,
        guard_cells=r.processing.guard_cells,
        scan_sector_deg=tuple(r.scan_sector_deg),
    )
    modes = []
    for name in scn.control.actions:
        m = scn.mode(name)
        modes.append(
            ModeConfig(
                name=name,
                kind="scan" if name.endswith("scan") else "track",
                n_pulses=m.n_pulses,
                n_beams=m.n_beams,
                tx_elements=n if name.startswith("fine") else max(1, n // 2),
                peak_power_w=m.peak_power_w,
                dwell_s=m.dwell_s,
                revisit_s=m.revisit_s,
            )
        )
    return radar, tuple(modes)


def resolve_background(scenario, background: str | None) -> str | None:
    """The background raster to run: ``"scenario"`` / ``"auto"`` mean the scenario's
    ``run.background_search`` (None for "none"); anything else is returned as given."""
    if background in ("scenario", "auto"):
        bg = scenario.run.background_search
        return None if bg == "none" else bg
    return background


@dataclass(frozen=True)
class EpochRecord:
    """One epoch: x_k (bin, -1 before the first), u_k, rho_k, C_u,k, x_{k+1} on the slow
    timescale, and everything the epoch produced (``result``: dwells, detections, tracks,
    simulation time)."""

    k: int
    phase: str
    state_bin: int
    action: int
    sinr_db: float
    resource_cost: float
    next_bin: int
    result: EpochResult = dataclasses.field(repr=False, compare=False)

    @property
    def t_s(self) -> float:
        """Simulation time at the end of the epoch [s]."""
        return self.result.t_s


#: an observer of the engine: called with every epoch's record, in order
Observer = Callable[[EpochRecord], None]
#: the state after the last epoch from (the epoch before it, the last epoch)
StateOf = Callable[[EpochRecord | None, EpochRecord], int]


class Engine:
    """Scene, physics, tracker and epochs of one scenario and seed (module doc)."""

    def __init__(
        self,
        scenario,
        *,
        observers: tuple[Observer, ...] = (),
        tracker: tracking.Tracker | None = None,
        fidelity: str | None = None,
        background: str | None = "scenario",
        epoch_options: dict[str, str] | None = None,
    ) -> None:
        self.scenario = scenario
        background = resolve_background(scenario, background)
        self.rng = streams(scenario.seed, SUBSYSTEMS)
        self.radar, self.modes = radar_from_scenario(scenario)
        fid = FIDELITY[scenario.run.fidelity] if fidelity is None else fidelity
        c = scenario.control
        self.grid = control.StateGrid(c.n_states, c.sinr_min_db, c.sinr_max_db)
        labels = [m.name for m in self.modes]
        if background is not None and (
            background not in labels or self.modes[labels.index(background)].kind != "scan"
        ):
            raise ValueError(f"background = {background!r} is not a scan action of {labels}")
        self.background = background
        opts = {
            "track_maintenance": scenario.run.track_maintenance,
            "state_task": scenario.run.state_task,
            **dict(epoch_options or {}),
        }
        if opts["track_maintenance"] == "background" and background is None:
            raise ValueError(
                "run.track_maintenance = 'background' maintains the tracks with "
                "the background search raster: background = None needs "
                "run.track_maintenance = 'action'"
            )
        self.epoch_config = EpochConfig(
            epoch_s=scenario.run.epoch_s,
            sinr_floor_db=c.no_detection_sinr_db,
            fidelity=fid,
            background_mode=None if background is None else labels.index(background),
            **opts,
        )
        self.physics = DwellPhysics(self.radar, self.modes, scenario.environment)
        self.physics.workers = resolve_workers(scenario.run.workers)
        self.scene = MovingScene(scenario, self.rng["scene"])
        self.tracker = tracking.Tracker() if tracker is None else tracker
        self.runner = EpochRunner(self.physics, self.epoch_config, self.tracker)
        self.observers = tuple(observers)
        self.k = 0
        self.state_bin: int | None = None
        #: the last two epochs' records (the closed loop's features need both)
        self.prev: EpochRecord | None = None
        self.last: EpochRecord | None = None

    @property
    def n_actions(self) -> int:
        return len(self.modes)

    @property
    def action_labels(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modes)

    def step(self, action: int, phase: str) -> EpochRecord:
        """Run epoch k with ``action`` from the current state; returns its record."""
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action = {action!r} not in 0..{self.n_actions - 1}")
        res = self.runner.run(self.scene, action, self.rng["physics"], self.rng["scene"])
        nxt = int(self.grid.bin(res.sinr_db))
        rec = EpochRecord(
            self.k,
            phase,
            -1 if self.state_bin is None else self.state_bin,
            action,
            res.sinr_db,
            res.resource_cost,
            nxt,
            res,
        )
        for observe in self.observers:
            observe(rec)
        self.state_bin = nxt
        self.prev, self.last = self.last, rec
        self.k += 1
        return rec

    def warm_up(
        self, n_epochs: int, *, progress: Callable[[], None] | None = None
    ) -> list[EpochRecord]:
        """Epochs cycling through the actions to populate the track table and give x_0."""
        out = []
        for k in range(n_epochs):
            out.append(self.step(k % self.n_actions, "warmup"))
            if progress is not None:
                progress()
        return out

    def explore(
        self,
        n_epochs: int,
        *,
        rule: str = "round_robin",
        progress: Callable[[], None] | None = None,
    ) -> list[EpochRecord]:
        """``n_epochs`` exploration epochs (module doc). Round robin: the next untried
        action of the current bin, starting at a random offset per bin. Balanced: an action
        least tried so far in the current cell (SINR bin, previous action), ties drawn at
        random — every action as often in each cell, so the states that carry the previous
        action's imprint (docs/state.md) get their tries of every action."""
        if rule not in EXPLORATION_RULES:
            raise ValueError(f"explore: rule = {rule!r} not one of {EXPLORATION_RULES}")
        if self.state_bin is None:
            self.warm_up(1)
        rng = self.rng["policy"]
        nxt = rng.integers(self.n_actions, size=self.grid.n_bins)
        tries = np.zeros((self.grid.n_bins, self.n_actions, self.n_actions), dtype=int)
        out = []
        for _ in range(n_epochs):
            i = self.state_bin
            if rule == "round_robin":
                u = int(nxt[i])
                nxt[i] = (u + 1) % self.n_actions
            elif rule == "balanced":
                row = tries[i, self.last.action if self.last is not None else 0]
                u = int(rng.choice(np.flatnonzero(row == row.min())))
                row[u] += 1
            else:
                u = int(rng.integers(self.n_actions))
            out.append(self.step(u, "exploration"))
            if progress is not None:
                progress()
        return out

    def closed_loop(
        self,
        policy: np.ndarray,
        bin_map: np.ndarray,
        n_epochs: int,
        *,
        progress: Callable[[], None] | None = None,
        state_of: StateOf | None = None,
    ) -> list[EpochRecord]:
        """``n_epochs`` epochs with u_k ~ policy[x_k] (policy (X, U)): x_k =
        bin_map[SINR bin of x_k], or ``state_of(prev, last)`` from the last two epochs'
        records (a state of SINR bin and features: :class:`sim.analysis.state.StateMap`)."""
        policy = np.asarray(policy, dtype=float)
        if policy.ndim != 2 or policy.shape[1] != self.n_actions:
            raise ValueError(
                f"closed_loop: policy shape {policy.shape} is not (X, {self.n_actions})"
            )
        cum = np.cumsum(policy, axis=1)
        cum[:, -1] = 1.0
        rng = self.rng["policy"]
        out = []
        for _ in range(n_epochs):
            if state_of is not None and self.last is not None:
                x = state_of(self.prev, self.last)
            else:
                x = int(bin_map[self.state_bin])
            row = cum[x]
            u = int(np.searchsorted(row, rng.random(), side="right"))
            out.append(self.step(min(u, self.n_actions - 1), "closed_loop"))
            if progress is not None:
                progress()
        return out
