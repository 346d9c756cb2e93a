"""Bad scenario inputs: each gives its precise report line (source, key path, rule), no traceback.

The expected rules below are written out by hand from the documented constraints
(docs/scenarios.md) and the physics they encode (e.g. one CPI lasts n_pulses / prf_hz;
the 3 dB beamwidth of a uniform 12-element half-wavelength array is 0.886/6 rad = 8.46 deg).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

import control
from sim.cli.main import main
from sim.scenario.environment import JammerSection
from sim.scenario.fields import ConfigError
from sim.scenario.io import load_scenario, scenario_from_dict, to_plain
from sim.scenario.radar import ArraySection, ModeSection, RadarSection
from sim.scenario.scenario import Scenario

ROOT_SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"

# (id, TOML text, key path, start of the rule). The source is the file name.
CASES: list[tuple[str, str, str, str]] = [
    ("unknown-top-key", "foo = 1", "foo", "unknown key (known: adversary, control,"),
    ("unknown-nested-key", "[radar.array]\nn_element = 12", "radar.array.n_element", "unknown key"),
    ("float-for-int", "[radar.array]\nn_elements = 12.5", "radar.array.n_elements", "must be int"),
    ("bool-for-int", "[radar.array]\nn_elements = true", "radar.array.n_elements", "must be int"),
    ("string-for-float", '[platform]\naltitude_m = "high"', "platform.altitude_m", "must be float"),
    ("nan", "[platform]\naltitude_m = nan", "platform.altitude_m", "must be finite"),
    (
        "below-range",
        "[platform]\naltitude_m = -5.0",
        "platform.altitude_m",
        "must be > 0 and <= 30000 (m)",
    ),
    (
        "above-range",
        "[radar.array]\nn_elements = 65",
        "radar.array.n_elements",
        "must be >= 2 and <= 64",
    ),
    (
        "bad-choice",
        '[control]\nmodel = "magic"',
        "control.model",
        "must be one of 'empirical', 'paper'",
    ),
    ("scalar-for-table", "radar = 3", "radar", "must be table"),
    (
        "short-pair",
        "[radar]\nscan_sector_deg = [-60.0]",
        "radar.scan_sector_deg",
        "must be array of 2 float",
    ),
    (
        "sector-order",
        "[radar]\nscan_sector_deg = [30.0, -30.0]",
        "radar.scan_sector_deg",
        "must have start < end",
    ),
    # 16 pulses at 3 kHz last 5.333 ms.
    (
        "dwell-shorter-than-cpi",
        "[radar.modes.fine_scan]\ndwell_s = 0.001",
        "radar.modes.fine_scan.dwell_s",
        "must be >= one CPI n_pulses / prf_hz = 0.005333 s",
    ),
    # 20 beams x 3 ms = 60 ms.
    (
        "frame-longer-than-revisit",
        "[radar.modes.coarse_scan]\nrevisit_s = 0.01",
        "radar.modes.coarse_scan.revisit_s",
        "must be >= n_beams * dwell_s = 0.03 s",
    ),
    # 120 deg / 4 beams = 30 deg spacing > 12.7 deg beamwidth (N = 8) -> 10 beams needed.
    (
        "beam-gaps",
        "[radar.modes.coarse_scan]\nn_beams = 4",
        "radar.modes.coarse_scan.n_beams",
        "beam spacing 30 deg exceeds the 3 dB beamwidth 12.7 deg: need >= 10 beams",
    ),
    (
        "fine-fewer-beams",
        "[radar.modes.coarse_scan]\nn_beams = 40\nrevisit_s = 0.2",
        "radar.modes.fine_scan.n_beams",
        "must be >= modes.coarse_scan.n_beams = 40",
    ),
    # N M = 12 * 16 = 192 for the fine modes.
    (
        "smi-too-few-cells",
        '[radar.processing]\nadaptive = "smi"\ntraining_cells = 100',
        "radar.processing.training_cells",
        "must be >= N * M + 1 = 129 for mode fine_scan",
    ),
    (
        "low-rank-too-few-cells",
        "[radar.processing]\ntraining_cells = 10",
        "radar.processing.training_cells",
        "must be >= N * M + 1 = 129 for mode fine_scan",
    ),
    (
        "64-elements-default-cells",
        "[radar.array]\nn_elements = 64",
        "radar.processing.training_cells",
        "must be >= N * M + 1 = 1025 for mode fine_scan",
    ),
    (
        "range-bins-too-few",
        "[radar.processing]\nn_range_bins = 100",
        "radar.processing.n_range_bins",
        "must be >= training_cells + 2 guard_cells + 1 = 261",
    ),
    (
        "fixed-rank-missing",
        '[radar.processing]\nrank = "fixed"',
        "radar.processing.fixed_rank",
        'must be >= 1 when rank = "fixed"',
    ),
    (
        "fixed-rank-unused",
        "[radar.processing]\nfixed_rank = 20",
        "radar.processing.fixed_rank",
        'is only used with rank = "fixed"',
    ),
    (
        "fixed-rank-too-big",
        '[radar.processing]\nrank = "fixed"\nfixed_rank = 64',
        "radar.processing.fixed_rank",
        "must be < N * M = 64 (smallest mode)",
    ),
    (
        "loading-missing",
        '[radar.processing]\nadaptive = "loaded_smi"',
        "radar.processing.diagonal_loading",
        'must be > 0 when adaptive = "loaded_smi"',
    ),
    # 200 us at 3 kHz: duty 0.6.
    (
        "duty-cycle",
        "[radar.waveform]\npulse_width_s = 2e-4",
        "radar.waveform.pulse_width_s",
        "duty cycle pulse_width_s * prf_hz = 0.6 must be <= 0.5",
    ),
    (
        "time-bandwidth",
        "[radar.waveform]\nbandwidth_hz = 1e5\npulse_width_s = 5e-6",
        "radar.waveform.pulse_width_s",
        "time-bandwidth product pulse_width_s * bandwidth_hz = 0.5",
    ),
    (
        "array-errors-length",
        "[radar.array]\nphase_errors_deg = [1.0, 2.0]",
        "radar.array.phase_errors_deg",
        "must be empty or have n_elements = 8 entries",
    ),
    (
        "regions-overlap",
        '[[environment.clutter_regions]]\nname = "a"\ngamma_db = -10.0\nrange_max_m = 5e3\n'
        '[[environment.clutter_regions]]\nname = "b"\ngamma_db = -20.0\nrange_min_m = 4e3',
        "environment.clutter_regions[1]",
        "overlaps clutter_regions[0] ('a')",
    ),
    (
        "region-inverted",
        '[[environment.clutter_regions]]\nname = "a"\ngamma_db = -10.0\nrange_min_m = 5e3\n'
        "range_max_m = 1e3",
        "environment.clutter_regions[0].range_max_m",
        "must be > range_min_m = 5000",
    ),
    (
        "region-missing-gamma",
        '[[environment.clutter_regions]]\nname = "a"',
        "environment.clutter_regions[0].gamma_db",
        "required key",
    ),
    (
        "jammer-intervals-unused",
        '[[environment.jammers]]\nname = "j"\nposition_m = [0.0, 5e4, 1e3]\njnr_db = 30.0\n'
        "on_intervals_s = [[0.0, 10.0]]",
        "environment.jammers[0].on_intervals_s",
        'is only used with schedule = "intervals"',
    ),
    (
        "jammer-intervals-unsorted",
        '[[environment.jammers]]\nname = "j"\nposition_m = [0.0, 5e4, 1e3]\njnr_db = 30.0\n'
        'schedule = "intervals"\non_intervals_s = [[10.0, 20.0], [5.0, 8.0]]',
        "environment.jammers[0].on_intervals_s",
        "interval 1 starts before interval 0 ends (sorted, disjoint)",
    ),
    (
        "jammer-intervals-empty",
        '[[environment.jammers]]\nname = "j"\nposition_m = [0.0, 5e4, 1e3]\njnr_db = 30.0\n'
        'schedule = "intervals"',
        "environment.jammers[0].on_intervals_s",
        'must not be empty when schedule = "intervals"',
    ),
    (
        "jammer-duplicate-name",
        '[[environment.jammers]]\nname = "j"\nposition_m = [0.0, 5e4, 1e3]\njnr_db = 30.0\n'
        '[[environment.jammers]]\nname = "j"\nposition_m = [1.0, 5e4, 1e3]\njnr_db = 20.0',
        "environment.jammers[1].name",
        "duplicates jammers[0].name",
    ),
    (
        "target-outside",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 4e3, 1e3]\nvelocity_mps = [0.0, 0.0, 0.0]',
        "targets[0].position_m",
        "starts outside the surveillance region x in [-30000, 30000], y in [5000, 60000] m",
    ),
    (
        "target-position-length",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 2e4]\nvelocity_mps = [0.0, 0.0, 0.0]',
        "targets[0].position_m",
        "must be array of 3 float",
    ),
    (
        "target-rcs-class",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 2e4, 1e3]\nvelocity_mps = [0.0, 0.0, 0.0]\n'
        'rcs_class = "blimp"',
        "targets[0].rcs_class",
        "must be one of 'uav', 'missile', 'fighter'",
    ),
    (
        "target-swerling",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 2e4, 1e3]\nvelocity_mps = [0.0, 0.0, 0.0]\n'
        "swerling = 5",
        "targets[0].swerling",
        "must be one of 0, 1, 2, 3, 4",
    ),
    (
        "target-underground",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 2e4, -10.0]\nvelocity_mps = [0.0, 0.0, 0.0]',
        "targets[0].position_m[2]",
        "altitude must be >= 0",
    ),
    # |(1500, 1500, 0)| = 2121 m/s.
    (
        "target-too-fast",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 2e4, 1e3]\n'
        "velocity_mps = [1500.0, 1500.0, 0.0]",
        "targets[0].velocity_mps",
        "speed 2121 m/s must be <= 2000",
    ),
    (
        "manoeuvres-overlap",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 2e4, 1e3]\nvelocity_mps = [0.0, 0.0, 0.0]\n'
        "[[targets.manoeuvres]]\nstart_s = 10.0\nduration_s = 20.0\n"
        "[[targets.manoeuvres]]\nstart_s = 25.0\nduration_s = 5.0",
        "targets[0].manoeuvres",
        "manoeuvre 1 starts before manoeuvre 0 ends",
    ),
    (
        "target-duplicate-name",
        '[[targets]]\nname = "t"\nposition_m = [0.0, 2e4, 1e3]\nvelocity_mps = [0.0, 0.0, 0.0]\n'
        '[[targets]]\nname = "t"\nposition_m = [1.0, 2e4, 1e3]\nvelocity_mps = [0.0, 0.0, 0.0]',
        "targets[1].name",
        "duplicates targets[0].name",
    ),
    (
        "target-missing-name",
        "[[targets]]\nposition_m = [0.0, 2e4, 1e3]\nvelocity_mps = [0.0, 0.0, 0.0]",
        "targets[0].name",
        "required key",
    ),
    (
        "no-targets-empirical",
        "targets = []",
        "targets",
        "the empirical model needs at least one target",
    ),
    (
        "sinr-range",
        "[control]\nsinr_min_db = 20.0\nsinr_max_db = 10.0",
        "control.sinr_max_db",
        "must be > sinr_min_db = 20",
    ),
    (
        "actions-repeat",
        '[control]\nactions = ["fine_scan", "fine_scan"]',
        "control.actions",
        "must not repeat an action",
    ),
    (
        "actions-unknown",
        '[control]\nactions = ["fine_scan", "dance"]',
        "control.actions[1]",
        "must be one of 'fine_scan', 'coarse_scan', 'fine_track', 'coarse_track'",
    ),
    (
        "actions-too-few",
        '[control]\nactions = ["fine_scan"]',
        "control.actions",
        "must have 2 to 4 items",
    ),
    (
        "structured-p-needs-floor",
        '[control]\nfisher_form = "structured_p"',
        "control.masking.pi_min",
        "must be > 0 to mask with fisher_form = 'structured_p'",
    ),
    ("paper-unknown-key", "[control.paper]\nKi = [1.0]", "control.paper.Ki", "unknown key"),
    (
        "paper-bad-length",
        "[control.paper]\nK_i = [0.1, 0.2, 0.3]",
        "control.paper.K_i",
        "PaperModelConfig: K_i has 3 entries, expected 10",
    ),
    (
        "sample-sizes-order",
        "[adversary]\nsample_sizes = [100, 50]",
        "adversary.sample_sizes",
        "must be strictly increasing",
    ),
    (
        "confusion-probability",
        "[adversary]\naction_confusion = 1.5",
        "adversary.action_confusion",
        "must be >= 0 and <= 1",
    ),
    # 10 states x 4 actions = 40 pairs.
    (
        "exploration-too-short",
        "[run]\nexploration_epochs = 10",
        "run.exploration_epochs",
        "must be >= n_states * len(actions) = 40 for the empirical model",
    ),
    (
        "no-epochs",
        '[control]\nmodel = "paper"\n[run]\nexploration_epochs = 0\nclosed_loop_epochs = 0',
        "run.closed_loop_epochs",
        "exploration_epochs + closed_loop_epochs must be >= 1",
    ),
    ("negative-seed", "[run]\nseed = -1", "run.seed", "must be >= 0 and <= 9223372036854775807"),
    (
        "bad-topic",
        '[run]\nlog_topics = ["control"]',
        "run.log_topics[0]",
        "is not a topic of a run (one of ['/physical/dwells'",
    ),
    # 6 targets x 3 beams x 6 ms / 20 ms = 5.4.
    (
        "track-timeline-overload",
        "[radar.modes.fine_track]\nrevisit_s = 0.02",
        "radar.modes.fine_track.revisit_s",
        "timeline load 8 targets * n_beams * dwell_s / revisit_s = 7.2 exceeds 1",
    ),
    (
        "track-revisit-longer-than-epoch",
        "[radar.modes.coarse_track]\nrevisit_s = 6.0",
        "radar.modes.coarse_track.revisit_s",
        "must be <= run.epoch_s = 5 s",
    ),
    # fine scan frame: 16 beams x 6 ms = 0.096 s.
    (
        "scan-frame-longer-than-epoch",
        "[run]\nepoch_s = 0.08",
        "radar.modes.fine_scan.n_beams",
        "one frame n_beams * dwell_s = 0.096 s exceeds run.epoch_s = 0.08 s",
    ),
    ("not-toml", "[radar\nx = 1", "", "not valid TOML"),
    (
        "background-not-a-scan",
        '[run]\nbackground_search = "fine_track"',
        "run.background_search",
        "must be one of 'none', 'fine_scan', 'coarse_scan'",
    ),
    (
        "background-none-with-background-tracks",
        '[run]\nbackground_search = "none"',
        "run.background_search",
        'run.track_maintenance = "background" maintains the tracks',
    ),
    (
        "background-not-an-action",
        '[control]\nactions = ["coarse_scan", "coarse_track"]',
        "run.background_search",
        "is not one of control.actions' scan actions ['coarse_scan']",
    ),
    (
        "bad-prior-mode",
        '[control]\ndirichlet_prior_mode = "empirical"',
        "control.dirichlet_prior_mode",
        "must be one of 'fitted', 'fixed'",
    ),
    (
        "bad-track-maintenance",
        '[run]\ntrack_maintenance = "both"',
        "run.track_maintenance",
        "must be one of 'background', 'action'",
    ),
]


def _issues(tmp_path, text, name="bad.toml"):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    return f, info.value.issues


@pytest.mark.parametrize(
    ("text", "path", "rule"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_gives_its_precise_message(tmp_path, text, path, rule):
    f, issues = _issues(tmp_path, text)
    matching = [i for i in issues if i.path == path and i.rule.startswith(rule)]
    assert matching, f"expected {path}: {rule!r}; got {[str(i) for i in issues]}"
    assert all(i.source == str(f) for i in matching)


def test_cases_are_distinct_and_at_least_thirty():
    assert len({c[0] for c in CASES}) == len(CASES) >= 30
    assert len({c[1] for c in CASES}) == len(CASES)


@pytest.mark.parametrize(
    ("text", "path", "rule"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_cli_reports_without_traceback_and_exits_2(tmp_path, capsys, text, path, rule):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"{f}: {path or '(top level)'} = " in err
    assert rule in err


def test_all_problems_are_reported_at_once(tmp_path):
    text = (
        "bogus = 1\n[platform]\naltitude_m = -1.0\n[radar.array]\nn_elements = 1\n"
        '[control]\nmodel = "magic"\n[run]\nseed = -3\n'
    )
    _, issues = _issues(tmp_path, text)
    assert [i.path for i in issues] == [
        "bogus",
        "platform.altitude_m",
        "radar.array.n_elements",
        "control.model",
        "run.seed",
    ]


def test_issue_line_format(tmp_path):
    f, issues = _issues(tmp_path, "[platform]\naltitude_m = -5.0")
    assert [str(i) for i in issues] == [
        f"{f}: platform.altitude_m = -5.0: must be > 0 and <= 30000 (m)"
    ]


def test_missing_file_is_reported(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_scenario(tmp_path / "nope.toml")
    assert [i.rule for i in info.value.issues] == ["file not found"]
    assert "(missing)" in str(info.value)


def test_bad_overrides_are_attributed_to_the_command_line():
    with pytest.raises(ConfigError) as info:
        load_scenario(
            None,
            overrides=["radar.array.n_elements", "targets.9.name=x", "radar.array.n_elements=1.5"],
            seed=-2,
        )
    got = [(i.source, i.path, i.rule.split(" (")[0]) for i in info.value.issues]
    assert got == [
        (
            "--set",
            "radar.array.n_elements",
            "--set 'radar.array.n_elements': expected KEY.PATH=VALUE",
        ),
        ("--set", "targets[9]", "index out of range"),
        ("--set", "radar.array.n_elements", "must be int"),
        ("--seed", "run.seed", "must be >= 0 and <= 9223372036854775807"),
    ]


def test_programmatic_construction_validates_too():
    with pytest.raises(ValueError, match=r"n_pulses = 1: must be >= 2 and <= 256 \(pulses\)"):
        ModeSection(1, 4, 1e3, 1e-3, 1.0)


def test_programmatic_types_are_checked_and_lists_become_tuples():
    with pytest.raises(ValueError, match=r"^array = 'x': must be table$"):
        RadarSection(array="x")
    with pytest.raises(ValueError, match=r"^n_elements = True: must be int$"):
        ArraySection(n_elements=True)
    a = ArraySection(gain_errors_db=[0.5] * 8)
    assert a.gain_errors_db == (0.5,) * 8
    j = JammerSection("j", [0.0, 2e4, 1.0], 3.0, "intervals", [[0.0, 1.0], [2.0, 3.0]])
    assert j.on_intervals_s == ((0.0, 1.0), (2.0, 3.0)) and hash(j)


def _leaf_paths(node, prefix=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaf_paths(v, (*prefix, k))
    elif isinstance(node, list) and node and isinstance(node[0], dict):
        for k, v in enumerate(node):
            yield from _leaf_paths(v, (*prefix, k))
    else:
        yield prefix


def test_random_bad_values_never_raise_anything_but_a_config_error():
    """Seeded fuzz: any value at any key gives a valid scenario or a ConfigError."""
    base = to_plain(Scenario())
    base["control"]["paper"] = to_plain(control.PaperModelConfig())  # fuzz its keys too
    paths = list(_leaf_paths(base))
    pool = ["x", -1, 0, 1, 2.5, -1e-9, 1e300, True, [], [1.0], [[1.0, 2.0]], {"a": 1}, [-5, 5]]
    rng = np.random.default_rng(8)
    n_errors = 0
    for _ in range(400):
        data = copy.deepcopy(base)
        for _ in range(int(rng.integers(1, 4))):
            path = paths[int(rng.integers(len(paths)))]
            node = data
            for seg in path[:-1]:
                node = node[seg]
            node[path[-1]] = copy.deepcopy(pool[int(rng.integers(len(pool)))])
        try:
            scenario_from_dict(data, source="fuzz")
        except ConfigError as exc:
            n_errors += 1
            assert exc.issues and all(str(i).startswith("fuzz: ") for i in exc.issues)
    assert n_errors > 300  # most random values are invalid somewhere


def test_a_table_rejected_by_its_layer_is_attributed_to_file_and_override():
    with pytest.raises(ConfigError) as info:
        load_scenario(ROOT_SCENARIOS / "paper.toml", overrides=["control.paper.K_i=3"])
    (issue,) = info.value.issues
    assert issue.source == "--set" and issue.path == "control.paper.K_i"
    assert issue.rule == "PaperModelConfig: K_i must be a list, got 3"


def test_a_type_error_does_not_hide_the_range_errors_of_other_keys(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(
        '[run]\nseed = -1\nepoch_s = "x"\n'
        '[radar]\nscan_sector_deg = [-100.0, 60.0]\n[radar.array]\nn_elements = "x"\n'
    )
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    paths = {i.path for i in info.value.issues}
    assert {"run.epoch_s", "run.seed", "radar.array.n_elements"} <= paths
    assert any(p.startswith("radar.scan_sector_deg") for p in paths), paths


def test_the_paper_model_ignores_the_background_raster(tmp_path):
    f = tmp_path / "paper.toml"
    f.write_text('[control]\nmodel = "paper"\nactions = ["coarse_scan", "coarse_track"]')
    assert load_scenario(f).run.background_search == "fine_scan"
