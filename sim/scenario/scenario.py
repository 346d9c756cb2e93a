"""A scenario: the validated, frozen content of one ``scenarios/*.toml`` file (DESIGN §8).

Sections (each a frozen dataclass; see ``docs/scenarios.md`` for every key):

========================  ==============================================================
``[platform]``            :class:`~sim.scenario.radar.PlatformSection`
``[radar]``               array, waveform, processing, the four modes, scan sector
``[environment]``         clutter, ``[[environment.clutter_regions]]``, ``[[environment.jammers]]``
``[[targets]]``           trajectories (initial state, manoeuvres) and RCS class
``[control]``             SINR bins, actions, Fisher form, masking budget, model
``[adversary]``           observation noise and confusion, estimator, sample sizes
``[run]``                 epochs per phase, seed, outputs, log chunking
========================  ==============================================================

Their modules: :mod:`~sim.scenario.radar` (platform and radar),
:mod:`~sim.scenario.environment`, :mod:`~sim.scenario.targets`, :mod:`~sim.scenario.model`
(control, adversary, run).

A missing section or key takes its default, so ``Scenario()`` is the default scenario
(``scenarios/default.toml`` spells it out). With ``control.model = "paper"`` the MDP comes
from ``[control.paper]`` (``control.PaperModelConfig``) and the physics sections are not
used; they still take (valid) defaults.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Any

from sim.scenario.environment import EnvironmentSection
from sim.scenario.fields import check, spec
from sim.scenario.model import AdversarySection, ControlSection, RunSection
from sim.scenario.radar import SCAN_MODES, ModeSection, PlatformSection, RadarSection
from sim.scenario.targets import TargetSection, default_targets

#: a scenario name usable as one path component on every OS (no separator, no '..')
SAFE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")


@dataclass(frozen=True)
class Scenario:
    """One scenario: every section, validated, frozen. ``Scenario()`` is the default."""

    name: str = spec(
        "default",
        doc="scenario name: a safe file name (letters, digits, '.', '_', '-'; not starting "
        "with '.'; at most 100 characters), the run's folder run.output_dir/<name>",
    )
    description: str = spec("", doc="free text")
    platform: PlatformSection = spec(doc="platform", default_factory=PlatformSection)
    radar: RadarSection = spec(doc="radar", default_factory=RadarSection)
    environment: EnvironmentSection = spec(doc="environment", default_factory=EnvironmentSection)
    targets: tuple[TargetSection, ...] = spec(
        doc="targets [[targets]]", default_factory=default_targets, max_len=100
    )
    control: ControlSection = spec(doc="control", default_factory=ControlSection)
    adversary: AdversarySection = spec(doc="adversary", default_factory=AdversarySection)
    run: RunSection = spec(doc="run", default_factory=RunSection)
    _doc_rules = (
        "name is a safe file name: 1 to 100 of the characters A-Z a-z 0-9 . _ -, not "
        "starting with '.' (it names the output folder; '../x' or '' would write elsewhere)",
        "target names are unique; every target starts inside the surveillance region",
        "scan modes: one frame n_beams * dwell_s <= run.epoch_s; track modes: revisit_s <= "
        "run.epoch_s",
        "track modes: timeline load n_targets * n_beams * dwell_s / revisit_s <= 1",
        'control.model = "empirical": at least one target, and exploration_epochs >= '
        "n_states * len(actions) (every state-action pair can be tried) and >= "
        "run.min_pair_visits * len(actions) (at least one SINR bin can become a state)",
        'control.model = "empirical": run.background_search is one of control.actions, or '
        '"none" with run.track_maintenance = "action"',
        'adversary.receiver (enabled, host = "target"): host_target < the number of targets',
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        if not SAFE_NAME.fullmatch(self.name):
            out.append(
                (
                    "name",
                    self.name,
                    "must be a safe file name: 1 to 100 of the characters A-Z a-z 0-9 . _ -, "
                    "not starting with '.' (it names the run's output folder)",
                )
            )
        seen: dict[str, int] = {}
        (x0, x1), (y0, y1) = self.environment.surveillance_x_m, self.environment.surveillance_y_m
        for k, t in enumerate(self.targets):
            if t.name in seen:
                out.append(
                    (f"targets[{k}].name", t.name, f"duplicates targets[{seen[t.name]}].name")
                )
            seen.setdefault(t.name, k)
            x, y, _ = t.position_m
            if not (x0 <= x <= x1 and y0 <= y <= y1):
                out.append(
                    (
                        f"targets[{k}].position_m",
                        list(t.position_m),
                        f"starts outside the surveillance region x in [{x0:g}, {x1:g}], "
                        f"y in [{y0:g}, {y1:g}] m",
                    )
                )
        epoch = self.run.epoch_s
        n_t = max(len(self.targets), 1)
        for name, m in self.radar.modes.items():
            key = f"radar.modes.{name}"
            if name in SCAN_MODES:
                frame = m.n_beams * m.dwell_s
                if frame > epoch:
                    out.append(
                        (
                            f"{key}.n_beams",
                            m.n_beams,
                            f"one frame n_beams * dwell_s = {frame:.4g} s exceeds "
                            f"run.epoch_s = {epoch:g} s",
                        )
                    )
            else:
                if m.revisit_s > epoch:
                    out.append(
                        (
                            f"{key}.revisit_s",
                            m.revisit_s,
                            f"must be <= run.epoch_s = {epoch:g} s (one update per epoch)",
                        )
                    )
                load = n_t * m.n_beams * m.dwell_s / m.revisit_s
                if load > 1:
                    out.append(
                        (
                            f"{key}.revisit_s",
                            m.revisit_s,
                            f"timeline load {n_t} targets * n_beams * dwell_s / revisit_s "
                            f"= {load:.3g} exceeds 1",
                        )
                    )
        if self.control.model == "empirical":
            bg = self.run.background_search
            if bg != "none" and bg not in self.control.actions:
                scans = [a for a in self.control.actions if a in SCAN_MODES]
                out.append(
                    (
                        "run.background_search",
                        bg,
                        f"is not one of control.actions' scan actions {scans} (or "
                        f'"none" with run.track_maintenance = "action")',
                    )
                )
            elif bg == "none" and self.run.track_maintenance == "background":
                out.append(
                    (
                        "run.background_search",
                        bg,
                        "run.track_maintenance = "
                        '"background" maintains the tracks with the background raster: '
                        'name a scan action, or set run.track_maintenance = "action"',
                    )
                )
            if not self.targets:
                out.append(("targets", [], "the empirical model needs at least one target"))
            pairs = self.control.n_states * len(self.control.actions)
            if self.run.exploration_epochs < pairs:
                out.append(
                    (
                        "run.exploration_epochs",
                        self.run.exploration_epochs,
                        f"must be >= n_states * len(actions) = {pairs} for the empirical model",
                    )
                )
            need = self.run.min_pair_visits * len(self.control.actions)
            if self.run.exploration_epochs < need:
                out.append(
                    (
                        "run.exploration_epochs",
                        self.run.exploration_epochs,
                        f"must be >= run.min_pair_visits * len(actions) = {need}: no SINR bin "
                        "can become a state otherwise (lower run.min_pair_visits, or "
                        "`mfrsim run --min-pair-visits N`)",
                    )
                )
        rx = self.adversary.receiver
        if rx.enabled and rx.host == "target" and rx.host_target >= len(self.targets):
            out.append(
                (
                    "adversary.receiver.host_target",
                    rx.host_target,
                    f"is not a target slot: the scenario has {len(self.targets)} [[targets]]",
                )
            )
        return out

    # conveniences for the engine ----------------------------------------------------
    @property
    def seed(self) -> int:
        return self.run.seed

    def mode(self, action: str) -> ModeSection:
        """The :class:`~sim.scenario.radar.ModeSection` of an action name."""
        return getattr(self.radar.modes, action)

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)
