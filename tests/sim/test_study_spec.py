"""Study files: parsing, sweep expansion, seeds, task keys and clear errors (sim.study.spec)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sim.study.spec import (
    StudyFileError,
    build_tasks,
    load_study,
    point_parameters,
    point_seed,
    quick_spec,
)

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper.toml"
STUDIES = Path(__file__).resolve().parents[2] / "scenarios" / "studies"

GOOD = f"""
[study]
name = "t"
scenario = "{PAPER}"
point = "paper-model"
seed = 5
seeds_per_point = 2
quantities = ["logdet_exact", "adversary_tv_policy"]

[sweep]
mode = "grid"
[sweep.parameters]
"control.paper.chi" = [5.0, 10.0, 20.0]
"control.paper.sinr_point" = ["centre", "left"]

[analysis]
exploration_visits = 30
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


def test_grid_expansion_order_seeds_and_keys(tmp_path):
    spec = load_study(_write(tmp_path, GOOD))
    pts = point_parameters(spec)
    assert len(pts) == 6
    assert pts[0] == {"control.paper.chi": 5.0, "control.paper.sinr_point": "centre"}
    assert pts[1] == {
        "control.paper.chi": 5.0,
        "control.paper.sinr_point": "left",
    }  # last key fastest
    tasks = build_tasks(spec)
    assert len(tasks) == 12
    # the seed of (point p, replicate r) is SeedSequence(study seed, spawn_key=(p, r)) by
    # default; with common random numbers it is spawn_key=(r,) at every point
    ss = np.random.SeedSequence(entropy=5, spawn_key=(3, 1))
    lo, hi = ss.generate_state(2, np.uint32)
    t31 = next(t for t in tasks if (t.point_index, t.replicate) == (3, 1))
    assert t31.seed == int(lo) | (int(hi) << 32) == point_seed(5, 3, 1)
    assert len({t.seed for t in tasks}) == 12 and len({t.key for t in tasks}) == 12
    crn = build_tasks(dataclasses.replace(spec, common_random_numbers=True))
    ss = np.random.SeedSequence(entropy=5, spawn_key=(1,))
    lo, hi = ss.generate_state(2, np.uint32)
    c31 = next(t for t in crn if (t.point_index, t.replicate) == (3, 1))
    assert c31.seed == int(lo) | (int(hi) << 32) == point_seed(5, None, 1)
    assert {t.seed for t in crn if t.replicate == 1} == {c31.seed}
    assert len({t.seed for t in crn}) == 2
    # resolved scenario carries the swept values and the model defaults
    assert t31.scenario["control"]["paper"]["chi"] == 10.0
    assert t31.scenario["control"]["paper"]["sinr_point"] == "left"
    assert len(t31.scenario["control"]["paper"]["K_i"]) == 10
    # keys are stable across parses and change with the seed
    assert [t.key for t in build_tasks(load_study(_write(tmp_path, GOOD)))] == [
        t.key for t in tasks
    ]
    other = build_tasks(load_study(_write(tmp_path, GOOD.replace("seed = 5", "seed = 6"))))
    assert not {t.key for t in other} & {t.key for t in tasks}


def test_list_mode_zips_and_quick_defaults(tmp_path):
    text = GOOD.replace('mode = "grid"', 'mode = "list"').replace(
        '"control.paper.sinr_point" = ["centre", "left"]',
        '"control.paper.sinr_max_db" = [30.0, 35.0, 40.0]',
    )
    spec = load_study(_write(tmp_path, text))
    pts = point_parameters(spec)
    assert [p["control.paper.sinr_max_db"] for p in pts] == [30.0, 35.0, 40.0]
    q = quick_spec(spec)  # no [quick]: first and last value, one seed
    assert q.seeds_per_point == 1
    assert q.parameters["control.paper.chi"] == (5.0, 20.0)


def test_shipped_studies_parse_and_their_quick_variants_build():
    files = sorted(STUDIES.glob("*.toml"))
    assert files
    for f in files:
        spec = load_study(f)
        assert build_tasks(quick_spec(spec))


BAD = [
    ("[study]\nscenario = 'x.toml'\n", "study.point: missing"),
    (GOOD.replace('point = "paper-model"', 'point = "nope"'), "study.point: 'nope' is not one of"),
    (
        GOOD.replace(str(PAPER), "missing.toml"),
        "study.scenario: base scenario 'missing.toml' not found",
    ),
    (GOOD.replace("seed = 5", "seed = -1"), r"study.seed: must be an integer >= 0, got -1"),
    (GOOD.replace("seeds_per_point = 2", "seeds_per_point = 0"), "study.seeds_per_point"),
    (GOOD.replace('"adversary_tv_policy"', '"bogus"'), "'bogus' is not a quantity"),
    (GOOD.replace('mode = "grid"', 'mode = "cube"'), "sweep.mode: 'cube' is not one of"),
    (
        GOOD.replace("[5.0, 10.0, 20.0]", "[]"),
        r"sweep.parameters.control.paper.chi: must be a non-empty",
    ),
    (GOOD.replace("[5.0, 10.0, 20.0]", "[5.0, 5.0]"), "has repeated values"),
    (GOOD.replace('mode = "grid"', 'mode = "list"'), "equal-length lists"),
    (
        GOOD.replace("exploration_visits = 30", "exploration_visits = 0"),
        r"analysis.exploration_visits: must be >= 1, got 0",
    ),
    (GOOD.replace("exploration_visits = 30", "explore = 3"), "analysis.explore: unknown setting"),
    (
        GOOD.replace("exploration_visits = 30", "exploration_visits = 'many'"),
        "analysis.exploration_visits: expected int",
    ),
    (GOOD + "\n[extra]\n", "extra: unknown table"),
    (GOOD.replace("name = ", "nmae = "), "study.nmae: unknown key"),
    ("[study\n", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "match"), BAD)
def test_bad_study_files_give_clear_errors(tmp_path, text, match):
    with pytest.raises(StudyFileError, match=match) as info:
        load_study(_write(tmp_path, text))
    assert "study.toml" in str(info.value) or "does not exist" in str(info.value)


def test_invalid_swept_value_names_point_and_key(tmp_path):
    text = GOOD.replace("[5.0, 10.0, 20.0]", "[5.0, -1.0]")
    spec = load_study(_write(tmp_path, text))
    with pytest.raises(StudyFileError, match=r"point 2 \(control.paper.chi=-1.0.*chi must be > 0"):
        build_tasks(spec)
    text = GOOD.replace('"control.paper.chi"', '"control.paper.cih"')
    with pytest.raises(StudyFileError, match=r"control\.paper\.cih = 5\.0: unknown key"):
        build_tasks(load_study(_write(tmp_path, text)))
    # a typo outside [control.paper] is no silent no-op either (the whole scenario is checked)
    text = GOOD.replace('"control.paper.chi"', '"control.chii"')
    with pytest.raises(StudyFileError, match=r"control\.chii = 5\.0: unknown key"):
        build_tasks(load_study(_write(tmp_path, text)))


def test_missing_file_error(tmp_path):
    with pytest.raises(StudyFileError, match="does not exist"):
        load_study(tmp_path / "nope.toml")


def test_analysis_keys_can_be_swept_and_are_checked(tmp_path):
    text = GOOD.replace(
        '"control.paper.sinr_point" = ["centre", "left"]',
        '"analysis.exploration_visits" = [10, 20]',
    ).replace("exploration_visits = 30", "posterior_draws = 3")
    tasks = build_tasks(load_study(_write(tmp_path, text)))
    assert [t.analysis["exploration_visits"] for t in tasks[:4]] == [10, 10, 20, 20]
    assert all(t.analysis["posterior_draws"] == 3 for t in tasks)
    assert "analysis" not in tasks[0].scenario  # not a scenario key
    bad = text.replace("[10, 20]", "[10, 0]")
    with pytest.raises(StudyFileError, match=r"analysis.exploration_visits: must be >= 1, got 0"):
        load_study(_write(tmp_path, bad))


def test_set_key_tables_and_arrays():
    from sim.study.spec import set_key

    t = {"targets": [{"rcs_db": 1.0}, {"rcs_db": 2.0}], "run": 3}
    set_key(t, "targets.1.rcs_db", 5.0)
    set_key(t, "environment.cnr_db", 30.0)
    assert t["targets"][1]["rcs_db"] == 5.0 and t["environment"] == {"cnr_db": 30.0}
    with pytest.raises(KeyError, match="targets.2: index '2' is not in an array of 2"):
        set_key(t, "targets.2.rcs_db", 1.0)
    with pytest.raises(KeyError, match="run is a value, not a table"):
        set_key(t, "run.seed", 1)


def test_linked_keys_vary_together_on_one_grid_axis(tmp_path):
    text = (
        GOOD
        + """
[[sweep.linked]]
"control.paper.sinr_min_db" = [0.0, 5.0]
"control.paper.sinr_max_db" = [35.0, 40.0]
"""
    )
    spec = load_study(_write(tmp_path, text))
    pts = point_parameters(spec)
    assert len(pts) == 3 * 2 * 2
    assert all(
        (p["control.paper.sinr_min_db"], p["control.paper.sinr_max_db"])
        in {(0.0, 35.0), (5.0, 40.0)}
        for p in pts
    )
    bad = text.replace("[35.0, 40.0]", "[35.0, 40.0, 45.0]")
    with pytest.raises(StudyFileError, match=r"sweep.linked\[0\]: keys that vary together"):
        load_study(_write(tmp_path, bad))
