r"""Point functions of a study: one resolved scenario and seed -> a dict of results.

Registry :data:`POINT_FUNCTIONS` (name -> :class:`PointFunction`); the study spec looks
point names up here, and nothing here imports the spec.

* ``"engine"``: the physical simulation explores the scenario and the run's pipeline makes
  the empirical MDP and the plans (:func:`sim.analysis.explore.explore`,
  :func:`sim.analysis.plans.estimate_mdp`, :func:`sim.analysis.plans.scenario_plans`): the
  same functions, settings and seed streams as ``mfrsim run`` with that seed, so a point
  with seed s has the empirical MDP, plans and log det F of ``mfrsim run --seed s``.
* ``"paper-model"``: the world is the paper's model (eq:Cost, eq:TransProb) with the
  scenario's ``[control.paper]`` settings; exploration samples ``exploration_visits``
  transitions from every (i, u), the costs are the model's c0, P_hat is the Dirichlet
  posterior mean (``control.dirichlet_mean``), and the plans come from
  :func:`sim.analysis.plans.solve_plans`. Cheap: a study over chi, K_i, t_u or the
  exploration budget on the paper's own model.

Both then measure (:func:`sim.study.measures.measure`). Randomness: named streams of the
point's seed (:mod:`sim.analysis.seeds`): the engine point uses the run's streams (scene,
physics, policy for the engine; adversary and posterior for the measures), the paper point
its own three (exploration, adversary, posterior).
"""

from __future__ import annotations

import copy
import json
import warnings
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

import control
from sim.analysis.explore import Transitions, explore
from sim.analysis.plans import estimate_mdp, scenario_plans, solve_plans
from sim.analysis.seeds import PAPER_POINT_STREAMS, streams
from sim.engine import Engine
from sim.errors import StudyFileError
from sim.jsonio import to_json
from sim.scenario.io import scenario_from_dict, to_plain
from sim.study.measures import COMMON_QUANTITIES, finite, measure
from sim.study.physics import PHYSICS_QUANTITIES, physics_quantities
from sim.study.synthetic import SYNTHETIC_QUANTITIES, resolve_synthetic, synthetic_point


def _is_form(v: Any) -> bool:
    try:
        control.canonical_form(v)
    except ValueError:
        return False
    return True


ANALYSIS_DEFAULTS: dict[str, Any] = {
    "prior_alpha": 0.5,
    "masking_budget": 0.2,
    "masking_form": "exact",
    "adversary_epochs": 2000,
    "posterior_draws": 32,
}

_ANALYSIS_RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "prior_alpha": (lambda v: v > 0, "> 0"),
    "masking_budget": (lambda v: v >= 0, ">= 0"),
    "masking_form": (_is_form, f"one of {list(control.FISHER_FORMS)}"),
    "adversary_epochs": (lambda v: v >= 1, ">= 1"),
    "posterior_draws": (lambda v: v >= 2, ">= 2"),
    "exploration_visits": (lambda v: v >= 1, ">= 1"),
    "min_pair_visits": (lambda v: v >= 2, ">= 2"),
    "warmup_epochs": (lambda v: v >= -1, ">= 0, or -1 for 2 |U| (as mfrsim run)"),
}


@dataclass(frozen=True)
class PointFunction:
    """A point function: ``run(resolved scenario, seed, analysis) -> dict``.

    quantities : the scalar names it reports; defaults : its [analysis] settings;
    resolve : scenario tables -> resolved, validated, JSON-able tables (raises ValueError).
    """

    name: str
    quantities: tuple[str, ...]
    defaults: Mapping[str, Any]
    resolve: Callable[[dict], dict]
    run: Callable[[dict, int, dict], dict]

    def check_analysis(self, analysis: Mapping[str, Any], *, where: str) -> None:
        """Unknown keys, wrong types and out-of-range values raise StudyFileError."""
        for k, v in analysis.items():
            if k not in self.defaults:
                raise StudyFileError(
                    f"{where}.{k}: unknown setting; point {self.name!r} has {sorted(self.defaults)}"
                )
            d = self.defaults[k]
            ok_type = (
                isinstance(v, str)
                if isinstance(d, str)
                else isinstance(v, int | float) and not isinstance(v, bool)
            )
            if isinstance(d, int) and not isinstance(d, bool) and not isinstance(v, int):
                ok_type = False
            if not ok_type:
                raise StudyFileError(f"{where}.{k}: expected {type(d).__name__}, got {v!r}")
            rule, text = _ANALYSIS_RULES[k]
            if not rule(v):
                raise StudyFileError(f"{where}.{k}: must be {text}, got {v!r}")

    def settings(self, analysis: Mapping[str, Any]) -> dict[str, Any]:
        return {**self.defaults, **analysis}


# ----------------------------------------------------------------------------- paper model


def _resolve_paper(scenario: dict) -> dict:
    # Every key is checked, so a typo in a swept or overridden key is an error, not a no-op.
    scn = scenario_from_dict(scenario, source="study point")
    if scn.control.model != "paper":
        raise ValueError(
            f"control.model = {scn.control.model!r}: the paper-model point needs 'paper' "
            "(use point = 'engine' for the physics)"
        )
    scen = copy.deepcopy(scenario)
    table = scen.get("control", {}).get("paper", {})
    if not isinstance(table, dict):
        raise ValueError("[control.paper] must be a table")
    known = set(control.PaperModelConfig.field_names())
    bad = sorted(set(table) - known)
    if bad:
        raise ValueError(f"unknown key control.paper.{bad[0]}; known: {sorted(known)}")
    cfg = control.PaperModelConfig(**table)
    scen.setdefault("control", {})["paper"] = {
        k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()
    }
    return scen


def paper_point(scenario: dict, seed: int, analysis: dict) -> dict:
    """The paper-model point (module doc)."""
    settings = PAPER_POINT.settings(analysis)
    cfg = control.PaperModelConfig(**scenario["control"]["paper"])
    truth = control.paper_model(cfg)
    rng = streams(seed, PAPER_POINT_STREAMS)
    n = int(settings["exploration_visits"])
    counts = rng["exploration"].multinomial(n, truth.P).astype(float)  # (U, X, X), n per row
    alpha = float(settings["prior_alpha"])
    P_hat = control.dirichlet_mean(counts, alpha)
    mdp = control.MDP(P_hat, np.asarray(truth.c))
    form = control.canonical_form(settings["masking_form"])
    plans = solve_plans(mdp, budget=float(settings["masking_budget"]), fisher_form=form)
    return measure(
        counts,
        alpha,
        mdp,
        plans,
        cfg.bin_sinr_db(),
        settings,
        fisher_form=form,
        rng_adversary=rng["adversary"],
        rng_posterior=rng["posterior"],
        truth=truth,
    )


PAPER_POINT = PointFunction(
    name="paper-model",
    quantities=(
        *COMMON_QUANTITIES,
        "true_masked_cost_ratio",
        "true_plan_cost_ratio",
        "true_logdet",
        "logdet_bias",
    ),
    defaults={**ANALYSIS_DEFAULTS, "exploration_visits": 200},
    resolve=_resolve_paper,
    run=paper_point,
)

# ----------------------------------------------------------------------------- engine


def _resolve_engine(scenario: dict) -> dict:
    scn = scenario_from_dict(scenario, source="study point")
    if scn.control.model != "empirical":
        raise ValueError(
            f"control.model = {scn.control.model!r}: the engine point needs 'empirical' "
            "(use point = 'paper-model' for the paper's model)"
        )
    plain = to_plain(scn)
    plain.get("run", {}).pop("seed", None)  # the study's per-point seed replaces run.seed
    return json.loads(json.dumps(plain))  # tuples -> lists: the canonical, hashable form


def explore_point(scenario: dict, seed: int, settings: dict):
    """(scenario, engine, exploration records, empirical MDP) of one point: the scenario at
    ``seed``, its ``warmup_epochs`` and exploration, states explored fewer than
    ``min_pair_visits`` times per action merged (the engine and listener points share it)."""
    data = copy.deepcopy(scenario)
    data.setdefault("run", {})["seed"] = int(seed) % (2**63)
    scn = scenario_from_dict(data, source="study point")
    eng = Engine(scn)
    warm = settings["warmup_epochs"]
    recs = explore(eng, warmup_epochs=None if warm < 0 else warm)
    emp = estimate_mdp(
        Transitions.from_records(recs),
        scn.control,
        min_pair_visits=int(settings["min_pair_visits"]),
    )
    return scn, eng, recs, emp


def engine_point(scenario: dict, seed: int, analysis: dict) -> dict:
    """The engine point (module doc): ``warmup_epochs`` (default 2 |U|, as ``mfrsim run``)
    then ``run.exploration_epochs``; bins explored fewer than ``min_pair_visits`` times per
    action merge into the nearest reachable one. The SINR of a state for the parametric
    fit is its bin's representative SINR (``control.sinr_point``)."""
    settings = ENGINE_POINT.settings(analysis)
    scn, eng, recs, emp = explore_point(scenario, seed, settings)
    c = scn.control
    plans = scenario_plans(emp, c)
    grid = control.StateGrid(c.n_states, c.sinr_min_db, c.sinr_max_db)
    bin_sinr = grid.centres_db if c.sinr_point == "centre" else grid.edges_db[:-1]
    settings = {
        **settings,
        "prior_alpha": emp.alpha,
        "masking_budget": c.masking.budget,
        "masking_form": c.fisher_form,
    }
    out = measure(
        emp.counts,
        emp.alpha,
        emp.mdp(),
        plans,
        bin_sinr[emp.bins],
        settings,
        fisher_form=c.fisher_form,
        rng_adversary=eng.rng["adversary"],
        rng_posterior=eng.rng["posterior"],
    )
    out["quantities"]["reachable_states"] = float(emp.n_states)
    out["quantities"]["sinr_mean_db"] = finite(np.mean([r.sinr_db for r in recs]))
    out["quantities"].update(physics_quantities(recs, scn))
    out["details"]["bins"] = emp.bins.tolist()
    out["details"]["bin_visits"] = emp.bin_visits.tolist()
    out["details"]["empirical_mdp"] = emp.to_dict()
    return out


ENGINE_POINT = PointFunction(
    name="engine",
    quantities=(*COMMON_QUANTITIES, "reachable_states", "sinr_mean_db", *PHYSICS_QUANTITIES),
    defaults={
        "adversary_epochs": ANALYSIS_DEFAULTS["adversary_epochs"],
        "posterior_draws": ANALYSIS_DEFAULTS["posterior_draws"],
        "min_pair_visits": 50,  # as mfrsim run (sim.analysis.run.run_scenario)
        "warmup_epochs": -1,  # -1: 2 |U|, as mfrsim run
    },
    resolve=_resolve_engine,
    run=engine_point,
)

SYNTHETIC_POINT = PointFunction(
    name="synthetic",
    quantities=SYNTHETIC_QUANTITIES,
    defaults={},
    resolve=resolve_synthetic,
    run=synthetic_point,
)

POINT_FUNCTIONS: dict[str, PointFunction] = {
    PAPER_POINT.name: PAPER_POINT,
    ENGINE_POINT.name: ENGINE_POINT,
    SYNTHETIC_POINT.name: SYNTHETIC_POINT,
}


def run_task(point: str, scenario: dict, seed: int, analysis: dict) -> dict:
    """Run one task (used by the executors; module-level so it pickles).

    Warnings raised inside the point (e.g. a solver's "solution may be inaccurate") are
    recorded, not shown: they go into the result's ``"warnings"`` list (category: message,
    sorted, deduplicated), so they reach the summary instead of a worker's stderr.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = POINT_FUNCTIONS[point].run(scenario, seed, analysis)
    result["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    return to_json(result)


# the listening adversary's point (issue 19; sim/study/listener_point.py)
from sim.study.listener_point import LISTENER_QUANTITIES, listener_point  # noqa: E402

LISTENER_POINT = PointFunction(
    name="listener",
    quantities=LISTENER_QUANTITIES,
    defaults={
        "adversary_epochs": ANALYSIS_DEFAULTS["adversary_epochs"],
        "min_pair_visits": 50,  # as mfrsim run
        "warmup_epochs": -1,  # -1: 2 |U|, as mfrsim run
    },
    resolve=_resolve_engine,
    run=listener_point,
)
POINT_FUNCTIONS[LISTENER_POINT.name] = LISTENER_POINT
