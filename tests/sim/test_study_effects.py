"""Effects, common random numbers and sequential replication of studies, checked on the
synthetic point whose effects are known (sim/study/synthetic.py; issue 21's "Done when").

Coverage: the paired t-interval of the effect of x on y is exact for the synthetic point's
Gaussian noise, so over R independent seeded studies the number of intervals that cover the
true effect is Binomial(R, level); the test accepts the central 99.8 % of that law (a
two-sided 1e-3 bound per tail), which a too-narrow interval (independent seeds, a wrong
variance) or a too-wide one (no common random numbers) both fail. The same bound on the
false-resolution rate of the null parameter.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sim.errors import StudyFileError
from sim.study import load_dataset, run_study
from sim.study.effects import paired_effects, paired_interval, record_values
from sim.study.points import run_task
from sim.study.report import study_axes
from sim.study.runner import next_seeds
from sim.study.spec import build_tasks, load_study, point_parameters

ROOT = Path(__file__).resolve().parents[2]
SYNTH = ROOT / "scenarios" / "studies" / "synthetic_crn.toml"

STUDY = """
[study]
scenario = "{base}"
point = "synthetic"
seed = 0
seeds_per_point = 8
quantities = ["y", "w"]
common_random_numbers = {crn}
[sweep.parameters]
"synthetic.x" = [0.0, 1.0]
"synthetic.w_offset" = [0.0, 2.0]
[overrides]
"synthetic.effect" = 0.5
{extra}
"""


def _spec(tmp_path, *, crn=True, extra=""):
    base = ROOT / "scenarios" / "studies" / "base" / "synthetic.toml"
    f = tmp_path / "s.toml"
    f.write_text(STUDY.format(base=base.as_posix(), crn=str(crn).lower(), extra=extra))
    return load_study(f)


def _run_in_process(spec, cache=None):
    """The tasks' records as run_tasks stores them, without a process pool (``cache``:
    records of earlier rounds, reused as the store would)."""
    tasks = build_tasks(spec)
    cache = {} if cache is None else cache
    for t in tasks:
        if t.key not in cache:
            cache[t.key] = {"result": run_task(spec.point, t.scenario, t.seed, t.analysis)}
    return tasks, cache


def _effects(spec, tasks, records):
    values = record_values(tasks, records, list(spec.quantities))
    return paired_effects(
        point_parameters(spec),
        study_axes(spec),
        values,
        level=spec.replication.level,
        targets=spec.replication.target_half_width,
    )


def _pick(effects, axis, quantity, **others):
    (e,) = [
        e
        for e in effects
        if e.axis == (axis,) and e.quantity == quantity and dict(e.others) == others
    ]
    return e


def _binomial_ok(k, n, p):
    lo, hi = stats.binom.ppf(1e-3, n, p), stats.binom.isf(1e-3, n, p)
    return lo <= k <= hi, (lo, hi)


def test_paired_interval_matches_a_t_interval_by_hand():
    d = [0.3, 0.5, 0.1, 0.7]
    m, h = paired_interval(d, 0.95)
    assert m == pytest.approx(0.4)
    assert h == pytest.approx(stats.t.ppf(0.975, 3) * np.std(d, ddof=1) / 2.0)
    assert paired_interval([1.0], 0.95) == (1.0, None) and paired_interval([], 0.9) == (None, None)


def test_common_random_numbers_share_seeds_and_narrow_the_paired_interval(tmp_path):
    crn, indep = _spec(tmp_path, crn=True), _spec(tmp_path, crn=False)
    t_crn, t_ind = build_tasks(crn), build_tasks(indep)
    by_rep = {}
    for t in t_crn:
        by_rep.setdefault(t.replicate, set()).add(t.seed)
    assert all(len(s) == 1 for s in by_rep.values())  # replicate r: one seed at every point
    assert len({t.seed for t in t_ind}) == len(t_ind)  # independent: every task its own
    # the paired s.d. of the effect on y is noise_sd sqrt(2) = 0.28 with CRN and
    # sqrt(2 (1 + 0.04)) = 1.44 without: the interval is ~5x narrower
    e_crn = _pick(
        _effects(crn, *_run_in_process(crn)), "synthetic.x", "y", **{"synthetic.w_offset": 0.0}
    )
    e_ind = _pick(
        _effects(indep, *_run_in_process(indep)), "synthetic.x", "y", **{"synthetic.w_offset": 0.0}
    )
    assert e_ind.half_width > 2.5 * e_crn.half_width


def test_reported_effect_covers_the_truth_at_its_level_and_the_null_is_not_resolved(tmp_path):
    spec = _spec(tmp_path)
    R, cover, null_resolved = 200, 0, 0
    for trial in range(R):
        s = dataclasses.replace(spec, seed=1000 + trial)
        effects = _effects(s, *_run_in_process(s))
        e = _pick(effects, "synthetic.x", "y", **{"synthetic.w_offset": 0.0})
        cover += abs(e.delta - 0.5) <= e.half_width  # the true effect: 0.5 * (1 - 0)
        n = _pick(effects, "synthetic.w_offset", "y", **{"synthetic.x": 0.0})
        null_resolved += n.resolved
    ok, bounds = _binomial_ok(cover, R, 0.95)
    assert ok, f"{cover}/{R} intervals cover the true effect, outside {bounds}"
    ok, bounds = _binomial_ok(null_resolved, R, 0.05)
    assert ok, f"the null parameter is resolved in {null_resolved}/{R} studies, outside {bounds}"


def test_sequential_replication_stops_at_its_target_and_keeps_coverage(tmp_path):
    extra = "[replication]\ntarget_half_width = { y = 0.15 }\nmax_seeds = 40\nseed_step = 4"
    spec = dataclasses.replace(_spec(tmp_path, extra=extra), seeds_per_point=4)
    R, cover, used = 100, 0, []
    for trial in range(R):
        s, cache = dataclasses.replace(spec, seed=5000 + trial), {}
        while True:
            tasks, records = _run_in_process(s, cache)
            more = next_seeds(s, tasks, records)
            if more is None:
                break
            s = dataclasses.replace(s, seeds_per_point=more)
        effects = _effects(s, tasks, records)
        e = _pick(effects, "synthetic.x", "y", **{"synthetic.w_offset": 0.0})
        assert e.target_reached or s.seeds_per_point == 40
        cover += abs(e.delta - 0.5) <= e.half_width
        used.append(s.seeds_per_point)
    # (t_{0.975} 0.28 / 0.15)^2 ~ 14 seeds reach the target; the stopping rule looks at the
    # interval's width only, which for Gaussian noise is independent of its centre
    assert 8 <= np.median(used) <= 24
    ok, bounds = _binomial_ok(cover, R, 0.95)
    assert ok, f"{cover}/{R} sequential intervals cover the true effect, outside {bounds}"


def test_the_shipped_synthetic_study_reports_the_known_effect_and_the_null(tmp_path):
    res = run_study(SYNTH, tmp_path / "syn", workers=0, plots=False)  # in this process
    s = res.summary
    assert s["common_random_numbers"] and res.rounds >= 2
    texts = {
        (tuple(e["axis"]), e["quantity"], tuple(e["others"].values())): e for e in s["effects"]
    }
    x_on_y = texts[(("synthetic.x",), "y", (0.0,))]
    assert x_on_y["resolved"] and x_on_y["ci"][0] <= 0.5 <= x_on_y["ci"][1]
    assert x_on_y["half_width"] <= 0.15 and x_on_y["text"].startswith(
        "effect of synthetic.x (0 -> 1, synthetic.w_offset = 0.0) on y: +0."
    )
    null = texts[(("synthetic.w_offset",), "y", (0.0,))]
    assert not null["resolved"] and "not resolved at" in null["text"]
    assert any("not resolved at" in f for f in s["findings"])
    # the labelled dataset: axes x replicates, the same numbers as the CSV
    ds = load_dataset(tmp_path / "syn")
    S = s["seeds_per_point"]
    assert ds.dims == ("synthetic.x", "synthetic.w_offset", "replicate")
    assert ds.coords["synthetic.x"] == {"synthetic.x": [0.0, 1.0]}
    assert ds.data["y"].shape == (2, 2, S) and len(ds.coords["replicate"]["seed"]) == S
    rows = list(csv.DictReader((tmp_path / "syn" / "results.csv").read_text().splitlines()))
    for row in rows:
        i = [0.0, 1.0].index(float(row["synthetic.x"]))
        j = [0.0, 2.0].index(float(row["synthetic.w_offset"]))
        assert ds.data["y"][i, j, int(row["replicate"])] == float(row["y"])
        assert ds.coords["replicate"]["seed"][int(row["replicate"])] == int(row["seed"])
    assert np.allclose(ds.mean("w")[:, 1] - ds.mean("w")[:, 0], 2.0, atol=0.2)


@pytest.mark.parametrize(
    "table, key",
    [
        ("[replication]\ntarget_half_width = { z = 0.1 }\nmax_seeds = 9", "target_half_width.z"),
        ("[replication]\ntarget_half_width = { y = -1 }\nmax_seeds = 9", "target_half_width.y"),
        ("[replication]\ntarget_half_width = { y = 0.1 }", "replication.max_seeds"),
        ("[replication]\nmax_seeds = 2", "replication.max_seeds"),
        ("[replication]\nlevel = 1.5", "replication.level"),
        ("[replication]\nseed_step = 0", "replication.seed_step"),
        ("[replication]\nwidth = 1", "replication.width"),
    ],
)
def test_bad_replication_keys_name_the_key(tmp_path, table, key):
    with pytest.raises(StudyFileError, match=key.replace(".", r"\.")):
        _spec(tmp_path, extra=table)


def test_bad_crn_value_names_the_key(tmp_path):
    with pytest.raises(StudyFileError, match="study.common_random_numbers"):
        _spec(tmp_path, crn="1")


def test_comparable_measures_reuse_the_fisher_and_crb_code():
    # dim F is the size of control.fisher.fim's matrix; the CRB-implied TV is
    # adversary.error_curve's capped first-order prediction per row
    import adversary
    import control
    from sim.study.measures import fisher_dimension

    rng = np.random.default_rng(3)
    for X, U in ((2, 2), (3, 2), (4, 3)):
        P = rng.dirichlet(np.ones(X), size=(U, X))
        mu = rng.dirichlet(np.ones(U), size=X)
        pi = control.stationary_occupation(P, mu)
        assert fisher_dimension(X, U, "exact") == control.fisher.fim(pi, P, "A").shape[0]
        both = control.fisher.fim(pi, P, "structured").shape[0]
        assert fisher_dimension(X, U, "structured_both") == both
        assert (
            fisher_dimension(X, U, "structured_mu") + fisher_dimension(X, U, "structured_p") == both
        )
        mdp = control.MDP(P, np.ones((X, U)))
        for comp, rows in (("policy", X), ("P", X * U)):
            curve = adversary.error_curve(
                mdp, mu, [500], n_runs=2, rng=np.random.default_rng(0), component=comp
            )
            got = adversary.crb_tv_mean(mdp, mu, 500, comp)
            assert got * rows == pytest.approx(curve.tv_sum_crb_capped[0])
    with pytest.raises(ValueError, match="no FIM determinant"):
        fisher_dimension(3, 2, "paper")
