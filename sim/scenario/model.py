"""The control, adversary and run sections of a scenario (DESIGN §5, §6, §8).

:class:`ControlSection` (``[control]``: SINR bins, actions, cost, Fisher form,
``[control.masking]``, the model and ``[control.paper]`` -> ``control.PaperModelConfig``),
:class:`AdversarySection` (``[adversary]``) and :class:`RunSection` (``[run]``). The
:class:`~sim.scenario.scenario.Scenario` holds them with the physics sections.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Any, Literal

from control import FISHER_FORMS as _FORM_REGISTRY
from control import PaperModelConfig, library_term
from physical import ReceiverConfig
from sim.scenario.fields import MISSING, Issue, check, spec
from sim.scenario.radar import MODE_NAMES, SCAN_MODES

#: the values of control.fisher_form: the names of the registry control.FISHER_FORMS
FISHER_FORMS = tuple(_FORM_REGISTRY)
#: the values of control.masking.problem
MASKING_PROBLEMS = ("none", "total_cost", "state_action_cost", "transition")


def _bcd_forms(need_log_p: bool) -> tuple[str, ...]:
    """The Fisher forms Algorithm 1 (``need_log_p`` False) or 2 (True) accepts: those with
    a well-posed masking term (``control.library_term``; Algorithm 2 also needs its
    log P part, p < 0)."""
    out = []
    for name in FISHER_FORMS:
        try:
            term = library_term(name, 2, 2)
        except ValueError:
            continue
        if term.p < 0 or not need_log_p:
            out.append(name)
    return tuple(out)


#: control.fisher_form values each masking problem accepts (None: every form)
PROBLEM_FORMS: dict[str, tuple[str, ...] | None] = {
    "none": None,
    "total_cost": None,
    "state_action_cost": _bcd_forms(False),
    "transition": _bcd_forms(True),
}


@dataclass(frozen=True)
class MaskingSection:
    """Masking of the sensing plan from the adversary (DESIGN §5, masking problems)."""

    problem: str = spec(
        "total_cost",
        doc="none (the unmasked plan runs); total-cost perturbation (eq:ECCMLog1 at "
        "`budget`); state-action cost (eq:ECCMLogCost, Algorithm 1 at `gamma1`, `gamma2`); "
        "transition (eq:ECCMLogTransition, Algorithm 2 at `gamma1`, `gamma2`)",
        choices=MASKING_PROBLEMS,
    )
    budget: float = spec(
        0.2,
        unit="fraction",
        doc="allowed extra average cost: c0.pi <= (1 + budget) c0.pi0 (problem = total_cost)",
        ge=0,
        le=10,
    )
    solver: str = spec(
        "ccp",
        doc="solver of problem = total_cost: convex-concave procedure, or SciPy SLSQP "
        "multistart (paper-style, best of `n_starts`); Algorithms 1 and 2 are their own "
        "block coordinate descents",
        choices=("ccp", "multistart"),
    )
    n_starts: int = spec(
        200, doc="random starts of the multistart solver (solver = multistart)", ge=1, le=100000
    )
    gamma1: float = spec(
        1.0,
        doc="Algorithm 1: weight of sum (c - c0)^2; Algorithm 2: weight of sum abs(P - P0) "
        "(problem = state_action_cost, transition)",
        gt=0,
        le=1e6,
    )
    gamma2: float = spec(
        1e-6,
        unit="cost^2",
        doc="weight of the Fisher term log det F(fisher_form) in Algorithms 1 and 2 "
        "(problem = state_action_cost, transition); eq:ECCMLog1's gamma = 2 Delta / lambda "
        "relates it to a budget (test-small at 20 %: about 6e-7)",
        gt=0,
        le=1e6,
    )
    pi_min: float = spec(
        0.0,
        doc="floor pi(i,u) >= pi_min (needed by the structured P blocks; problem = total_cost)",
        ge=0,
        lt=1,
    )
    _doc_rules = ("solver = multistart and pi_min > 0 need problem = total_cost",)

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        if self.solver == "multistart" and self.problem != "total_cost":
            out.append(
                (
                    "solver",
                    self.solver,
                    f"applies to problem = 'total_cost' only (problem = {self.problem!r} is "
                    "solved by its own block coordinate descent)",
                )
            )
        if self.pi_min > 0 and self.problem not in ("none", "total_cost"):
            out.append(
                (
                    "pi_min",
                    self.pi_min,
                    f"applies to problem = 'total_cost' only (Algorithms 1 and 2 have no "
                    f"floor; problem = {self.problem!r})",
                )
            )
        return out


#: the radar-observable candidate features of the state (sim.analysis.features)
STATE_FEATURES = (
    "n_confirmed",
    "track_range",
    "closing",
    "interference",
    "previous_bin",
    "previous_mode",
)


@dataclass(frozen=True)
class StateSection:
    """The state of the empirical MDP: the SINR bin, extended by radar-observable features
    (docs/state.md, issue 17)."""

    select: str = spec(
        "auto",
        doc="fixed: the state is the SINR bin x `features` as given ([] is the paper's "
        "SINR-only state); auto: chosen from the exploration data among `features` "
        "(control.select_state: Markov tests at 1 %, cross-validated deviance, lumping)",
        choices=("fixed", "auto"),
    )
    features: tuple[str, ...] = spec(
        STATE_FEATURES,
        doc="the features of the state (select = fixed) or the candidates offered to the "
        "selection (select = auto)",
        choices=STATE_FEATURES,
        max_len=len(STATE_FEATURES),
    )
    _doc_rules = ("select = auto needs at least one candidate in features; no repeats",)

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        if len(set(self.features)) != len(self.features):
            out.append(("features", list(self.features), "must not repeat a feature"))
        if self.select == "auto" and not self.features:
            out.append(("features", [], "select = 'auto' needs at least one candidate feature"))
        return out


@dataclass(frozen=True)
class ControlSection:
    """The slow timescale: SINR-bin states, actions, cost, Fisher form, masking, model."""

    model: str = spec(
        "empirical",
        doc="empirical MDP from simulated epochs, or the paper's "
        "parametric model ([control.paper])",
        choices=("empirical", "paper"),
    )
    n_states: int = spec(10, doc="uniform SINR bins |X|", ge=2, le=100)
    sinr_min_db: float = spec(0.0, unit="dB", doc="lower edge of the first bin", ge=-50, le=100)
    sinr_max_db: float = spec(35.0, unit="dB", doc="upper edge of the last bin", ge=-50, le=100)
    sinr_point: str = spec(
        "centre", doc="SINR that represents a bin in the cost", choices=("centre", "left")
    )
    no_detection_sinr_db: float = spec(
        0.0,
        unit="dB",
        doc="measured SINR of an epoch without detections or confirmed tracks",
        ge=-50,
        le=100,
    )
    actions: tuple[str, ...] = spec(
        MODE_NAMES, doc="actions (radar modes), in order", choices=MODE_NAMES, min_len=2, max_len=4
    )
    cost: str = spec(
        "paper",
        doc="cost: C_rho C_u of eq:Cost from the measured SINR and the spent "
        "timeline/energy (the only cost implemented; the key names it for the reader)",
        choices=("paper",),
    )
    chi_db: float = spec(
        10.0, unit="dB", doc="chi of C_rho = 1 - tanh(rho_dB / chi)", gt=0, le=1000
    )
    dirichlet_prior_mode: str = spec(
        "fitted",
        doc="fitted: the Dirichlet concentration of P_ij(u) by type-II maximum likelihood on "
        "the exploration counts (adversary.fit_dirichlet_concentration); fixed: "
        "control.dirichlet_prior",
        choices=("fitted", "fixed"),
    )
    dirichlet_prior: float = spec(
        1.0,
        doc='Dirichlet pseudo-count of the estimated P_ij(u) (dirichlet_prior_mode = "fixed")',
        gt=0,
        le=1000,
    )
    fisher_form: str = spec(
        "exact",
        doc="log det F of the adversary: exact free-entries-of-A "
        "form, the paper's eq:detFIM1, or structured theta = (mu, P) blocks",
        choices=FISHER_FORMS,
    )
    masking: MaskingSection = spec(doc="masking problem", default_factory=MaskingSection)
    paper: object | None = spec(
        None,
        doc="the paper's constants, read by "
        'control.PaperModelConfig (model = "paper"; '
        "omitted: its defaults)",
    )
    state: StateSection = spec(
        doc="the state of the empirical MDP (SINR bin x features)", default_factory=StateSection
    )
    _doc_rules = (
        "sinr_min_db < sinr_max_db; actions are unique",
        "structured_p / structured_both with masking.problem = total_cost need masking.pi_min > 0",
        "masking.pi_min < 1 / (n_states * len(actions))",
        "masking.problem = state_action_cost needs fisher_form exact, paper or "
        "structured_mu; transition needs exact or paper",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        if self.paper is not None:
            if not isinstance(self.paper, PaperModelConfig):
                out.append(("paper", self.paper, "must be a control.PaperModelConfig"))
        if not self.sinr_min_db < self.sinr_max_db:
            out.append(
                ("sinr_max_db", self.sinr_max_db, f"must be > sinr_min_db = {self.sinr_min_db:g}")
            )
        if len(set(self.actions)) != len(self.actions):
            out.append(("actions", list(self.actions), "must not repeat an action"))
        if (
            self.fisher_form in ("structured_p", "structured_both")
            and self.masking.problem == "total_cost"
            and self.masking.pi_min <= 0
        ):
            out.append(
                (
                    "masking.pi_min",
                    self.masking.pi_min,
                    f"must be > 0 to mask with fisher_form = {self.fisher_form!r} (its "
                    "log det -> -inf at the unmasked plan)",
                )
            )
        n_pairs = self.n_states * len(self.actions)
        if not self.masking.pi_min < 1.0 / n_pairs:
            out.append(
                (
                    "masking.pi_min",
                    self.masking.pi_min,
                    f"must be < 1 / (n_states * len(actions)) = {1.0 / n_pairs:.4g} (a plan "
                    "puts pi >= pi_min on every state-action pair)",
                )
            )
        forms = PROBLEM_FORMS[self.masking.problem]
        if forms is not None and self.fisher_form not in forms:
            out.append(
                (
                    "fisher_form",
                    self.fisher_form,
                    f"masking.problem = {self.masking.problem!r} needs one of {list(forms)} "
                    "(the other forms' masking term is ill-posed)",
                )
            )
        return out

    @property
    def prior_alpha(self) -> float | Literal["fitted"]:
        """The ``alpha`` argument of ``control.estimate_empirical_mdp``: "fitted" or the fixed
        ``dirichlet_prior`` (which is also the fit's fall-back)."""
        if self.dirichlet_prior_mode == "fitted":
            return "fitted"
        return float(self.dirichlet_prior)

    @property
    def paper_config(self) -> PaperModelConfig:
        """``control.PaperModelConfig`` of ``[control.paper]`` (defaults if omitted)."""
        return self.paper if self.paper is not None else PaperModelConfig()

    @classmethod
    def _coerce_paper(cls, value: Any, path: str, source: str, issues: list[Issue]) -> Any:
        """Build ``control.PaperModelConfig`` from the ``[control.paper]`` table."""
        if not isinstance(value, dict):
            issues.append(Issue(source, path, value, "must be a table"))
            return MISSING
        known = {f.name for f in dataclasses.fields(PaperModelConfig) if f.init}
        bad = False
        for k in value:
            if k not in known:
                issues.append(
                    Issue(
                        source,
                        f"{path}.{k}",
                        value[k],
                        f"unknown key (known: {', '.join(sorted(known))})",
                    )
                )
                bad = True
        if bad:
            return MISSING
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
        try:
            return PaperModelConfig(**kw)
        except (ValueError, TypeError) as exc:
            # The config's messages start with the field they are about
            # ("PaperModelConfig: K_i has 3 entries, expected 10"): name that key.
            match = re.match(r"PaperModelConfig: (\w+)", str(exc))
            key = match.group(1) if match and match.group(1) in value else None
            for k in [] if key else kw:  # else: the first key that is bad on its own
                try:
                    PaperModelConfig(**{k: kw[k]})
                except (ValueError, TypeError):
                    key = k
                    break
            if key is None:
                issues.append(Issue(source, path, dict(value), str(exc)))
            else:
                issues.append(Issue(source, f"{path}.{key}", value[key], str(exc)))
            return MISSING
        except Exception as exc:  # noqa: BLE001 - another layer's check: report, never crash
            issues.append(
                Issue(
                    source,
                    path,
                    dict(value),
                    f"rejected by control.PaperModelConfig ({type(exc).__name__}: {exc})",
                )
            )
            return MISSING


@dataclass(frozen=True)
class ReceiverSection:
    """The listening adversary's intercept receiver: host, physics, training (docs/intercept.md)."""

    enabled: bool = spec(
        False,
        doc="run the intercept receiver and the listening adversary beside the label "
        "adversary (false: the label adversary only)",
    )
    host: str = spec(
        "fixed",
        doc="fixed: at position_m in the frame that paces the platform (a stand-off ESM "
        "platform); target: on the target of slot host_target (its RWR)",
        choices=("fixed", "target"),
    )
    host_target: int = spec(
        0, doc="index into [[targets]] of the host (host = target)", ge=0, le=99
    )
    position_m: tuple[float, float, float] = spec(
        (0.0, 60000.0, 3000.0),
        unit="m",
        doc="fixed host: (along-track x relative to the platform, cross-track y, altitude z)",
        ge=-1e7,
        le=1e7,
    )
    sensitivity_dbm: float = spec(
        -65.0,
        unit="dBm",
        doc="a pulse is detected when its measured power exceeds this",
        ge=-150,
        le=50,
    )
    bandwidth_hz: float = spec(
        10e6, unit="Hz", doc="receiver bandwidth B of the noise k T0 B F", gt=0, le=1e11
    )
    noise_figure_db: float = spec(10.0, unit="dB", doc="noise figure F", ge=0, le=40)
    antenna_gain_db: float = spec(0.0, unit="dBi", doc="antenna gain G_r", ge=-30, le=50)
    losses_db: float = spec(
        3.0,
        unit="dB",
        doc="L of the one-way equation (line, polarisation, atmosphere)",
        ge=0,
        le=60,
    )
    rise_time_s: float = spec(
        100e-9,
        unit="s",
        doc="leading-edge rise time t_r of the TOA and PW accuracy laws",
        gt=0,
        le=1e-3,
    )
    df_beamwidth_deg: float = spec(
        60.0,
        unit="deg",
        doc="DF antenna beamwidth theta_B of the AOA accuracy law",
        gt=0,
        le=360,
    )
    training_epochs: int = spec(
        200,
        unit="epochs",
        doc="labelled emissions the mode classifier is trained on: an exploration run of "
        "the same scenario with its own seed (the listener stream)",
        ge=8,
        le=1_000_000,
    )
    range_classes_km: tuple[float, ...] = spec(
        (40.0, 80.0),
        unit="km",
        doc="edges of the host's own-range classes, the receiver's side of the state",
        gt=0,
        le=10000,
        max_len=20,
    )
    _doc_rules = ("range_classes_km strictly increasing",)

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        s = self.range_classes_km
        if any(b <= a for a, b in zip(s, s[1:], strict=False)):
            return [("range_classes_km", list(s), "must be strictly increasing")]
        return []

    def to_config(self):
        """``physical.ReceiverConfig`` of the physics keys."""
        return ReceiverConfig(
            sensitivity_dbm=self.sensitivity_dbm,
            bandwidth_hz=self.bandwidth_hz,
            noise_figure_db=self.noise_figure_db,
            antenna_gain_db=self.antenna_gain_db,
            losses_db=self.losses_db,
            rise_time_s=self.rise_time_s,
            df_beamwidth_deg=self.df_beamwidth_deg,
        )


@dataclass(frozen=True)
class AdversarySection:
    """The adversary observing (x_k, u_k): its observation noise and estimator (DESIGN §6)."""

    sinr_noise_db: float = spec(
        0.0,
        unit="dB",
        doc="std of the adversary's SINR measurement before binning (0 = sees the state exactly)",
        ge=0,
        le=30,
    )
    action_confusion: float = spec(
        0.0, doc="probability of misreading the action (uniform over the others)", ge=0, le=1
    )
    estimator: str = spec(
        "mle", doc="count MLE or Bayesian (Dirichlet posterior mean)", choices=("mle", "bayes")
    )
    dirichlet_prior: float = spec(
        1.0, doc='Dirichlet pseudo-count (estimator = "bayes")', gt=0, le=1000
    )
    sample_sizes: tuple[int, ...] = spec(
        (100, 300, 1000, 3000, 10000),
        unit="epochs",
        doc="trajectory lengths N for error-vs-N curves",
        ge=1,
        le=10_000_000,
        min_len=1,
        max_len=50,
    )
    n_trials: int = spec(50, doc="Monte Carlo repetitions per sample size", ge=1, le=100000)
    receiver: ReceiverSection = spec(
        doc="intercept receiver (the listening adversary)", default_factory=ReceiverSection
    )
    _doc_rules = ("sample_sizes strictly increasing",)

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        s = self.sample_sizes
        if any(b <= a for a, b in zip(s, s[1:], strict=False)):
            return [("sample_sizes", list(s), "must be strictly increasing")]
        return []


@dataclass(frozen=True)
class RunSection:
    """Epochs per phase, seed, epoch length, fidelity, outputs and log settings."""

    seed: int = spec(
        0, doc="master seed (np.random.SeedSequence; one stream per subsystem)", ge=0, le=2**63 - 1
    )
    epoch_s: float = spec(
        5.0, unit="s", doc="simulated duration of one decision epoch", gt=0, le=3600
    )
    exploration_epochs: int = spec(
        2000,
        unit="epochs",
        doc="exploration phase (every action in every reachable state)",
        ge=0,
        le=10_000_000,
    )
    closed_loop_epochs: int = spec(
        1200, unit="epochs", doc="closed-loop phase under the (masked) plan", ge=0, le=10_000_000
    )
    min_pair_visits: int = spec(
        50,
        doc="a SINR bin is a state of the empirical MDP when explored >= this many times "
        "per action (rarer bins merge into the nearest); `mfrsim run --min-pair-visits` "
        "overrides it",
        ge=2,
        le=10_000_000,
    )
    exploration: str = spec(
        "round_robin",
        doc="action choice while exploring: round robin in each SINR bin, uniform at random, "
        "or balanced (an action least tried in the cell of SINR bin and previous action)",
        choices=("round_robin", "uniform", "balanced"),
    )
    fidelity: str = spec(
        "fast",
        doc="fast: the named detector's statistic and SINR loss drawn from their laws "
        "(physical.detector_statistic_draw); full_cpi: physical.process_cpi on a window of "
        "training and test range bins around each illuminated target (per-bin statistics "
        "logged)",
        choices=("fast", "full_cpi"),
    )
    workers: int = spec(
        0,
        doc="processes that share the full CPI's range windows of each frame (fidelity "
        "full_cpi; the fast fidelity runs in one): 0 one per CPU (1 inside a study's worker "
        "processes), 1 this process alone; the same results for any number",
        ge=0,
        le=256,
    )
    background_search: str = spec(
        "fine_scan",
        doc="scan action run as a background search raster in every epoch (its detections "
        "feed the tracker, not the measured SINR; its resources are not in C_u), or none",
        choices=("none", *SCAN_MODES),
    )
    track_maintenance: str = spec(
        "background",
        doc="which measurements update the track table: the background search raster's "
        "only (the table's law is then the same whatever the plan) or the action's dwells' "
        "as well",
        choices=("background", "action"),
    )
    state_task: str = spec(
        "mean",
        doc="measured SINR of an epoch: mean in dB over its detections / revisited tracks, "
        "or that of one drawn at random",
        choices=("mean", "random"),
    )
    output_dir: str = spec(
        "runs", doc="directory for the log, summary and plots (relative to the working directory)"
    )
    log: bool = spec(True, doc="write the MCAP run log")
    plots: bool = spec(True, doc="write PNG plots")
    log_topics: tuple[str, ...] = spec(
        (),
        doc="topics to log, e.g. ['/control/epoch', '/control/mdp', '/run/summary'], or the "
        "groups 'mfrsim' / 'foxglove' (the companion topics); a leading '-' drops a topic or "
        "group, e.g. ['-foxglove'] (empty: all; replay needs /control/epoch, /control/mdp "
        "and /control/plan)",
    )
    log_chunk_size_bytes: int = spec(
        1 << 20, unit="bytes", doc="MCAP chunk size", ge=1024, le=1 << 30
    )
    log_flush_every_epochs: int = spec(
        10,
        unit="epochs",
        doc="flush the log every this many epochs (a killed run loses at most these)",
        ge=1,
        le=10_000_000,
    )
    log_compression: str = spec("zstd", doc="chunk compression", choices=("zstd", "none"))
    _doc_rules = (
        "exploration_epochs + closed_loop_epochs >= 1",
        "log_topics are topics or groups of a run (docs/runlog.md), maybe after '-', each once",
    )

    def __post_init__(self) -> None:
        check(self)

    def _consistency(self) -> list[tuple[str, Any, str]]:
        out: list[tuple[str, Any, str]] = []
        if self.exploration_epochs + self.closed_loop_epochs < 1:
            out.append(
                (
                    "closed_loop_epochs",
                    self.closed_loop_epochs,
                    "exploration_epochs + closed_loop_epochs must be >= 1",
                )
            )
        from sim.log.run_topics import log_topics_issues  # here: sim.log imports sim.scenario

        out += log_topics_issues(self.log_topics)
        return out


#: the ``control.model`` each command works on (`mfrsim validate --for COMMAND` checks it)
COMMAND_MODEL = {"run": "empirical", "plan": "paper", "mask": "paper"}


def command_model_issue(control_section, command: str) -> str | None:
    """Why ``command`` refuses a scenario with this ``[control]`` section's model (None:
    it accepts it): `run` estimates the empirical model from the physics, `plan` and `mask`
    work on the paper's model."""
    need = COMMAND_MODEL[command]
    if control_section.model == need:
        return None
    other = "`mfrsim run`" if need == "paper" else "`mfrsim plan` / `mfrsim mask`"
    return (
        f"control.model = {control_section.model!r}: `mfrsim {command}` works on the "
        f"{need} model (control.model = {need!r}); the {control_section.model} model is "
        f"for {other}"
    )
