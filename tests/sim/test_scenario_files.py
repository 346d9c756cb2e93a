"""Scenario files, overrides, the resolved TOML round trip, the layers' configs, the docs."""

from __future__ import annotations

import argparse
import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

import control
import physical
from sim import Scenario, add_scenario_arguments, load_scenario, scenario_to_toml
from sim.cli.main import InputError, main
from sim.scenario.docs import DEFAULT_PATH, DOC_PATH, default_toml, scenarios_markdown
from sim.scenario.environment import JammerSection
from sim.scenario.io import (
    parse_override,
    parse_toml_text,
    scenario_from_args,
    scenario_from_dict,
    with_legacy_defaults,
)

ROOT = Path(__file__).resolve().parents[2]


def test_default_toml_is_the_default_scenario():
    assert DEFAULT_PATH.read_text() == default_toml(), "run python -m sim.scenario.docs"
    assert load_scenario(ROOT / "scenarios" / "default.toml") == Scenario()
    assert load_scenario(None) == Scenario()


def test_default_is_an_s_band_airborne_radar():
    # the engine's working physics (docs/engine.md): S band, so several SINR bins are reached
    s = Scenario()
    assert 2e9 <= s.radar.waveform.carrier_hz <= 4e9
    assert 8 <= s.radar.array.n_elements <= 16
    assert all(8 <= m.n_pulses <= 16 for _, m in s.radar.modes.items())
    assert 1e3 <= s.radar.waveform.prf_hz <= 10e3
    assert 2 <= len(s.targets) <= 8  # the moving engagement: eight targets, five classes
    assert s.control.model == "empirical"


def test_paper_toml_builds_the_papers_config():
    s = load_scenario(ROOT / "scenarios" / "paper.toml")
    assert s.control.model == "paper"
    assert isinstance(s.control.paper, control.PaperModelConfig)
    assert s.control.paper_config == control.PaperModelConfig()
    assert s.name == "paper"  # a file without a name takes its stem


def test_empty_file_is_the_default(tmp_path):
    f = tmp_path / "empty.toml"
    f.write_text("")
    assert load_scenario(f) == dataclasses.replace(Scenario(), name="empty")


def test_partial_table_keeps_the_other_defaults(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[radar.modes.fine_scan]\nn_pulses = 12\n")
    s = load_scenario(f)
    d = Scenario().radar.modes.fine_scan
    assert s.radar.modes.fine_scan == dataclasses.replace(d, n_pulses=12)
    assert s.radar.modes.coarse_scan == Scenario().radar.modes.coarse_scan


@pytest.mark.parametrize(
    ("text", "path", "value"),
    [
        ("a.b=3", ("a", "b"), 3),
        ("a.b=2.5e3", ("a", "b"), 2500.0),
        ("a=true", ("a",), True),
        ('a="x y"', ("a",), "x y"),
        ("a=paper", ("a",), "paper"),
        ("a=[1, 2]", ("a",), [1, 2]),
        ("t.0.name=uav", ("t", 0, "name"), "uav"),
        ("a.b = 7", ("a", "b"), 7),
    ],
)
def test_parse_override(text, path, value):
    assert parse_override(text) == (path, value)


def test_overrides_and_seed_apply():
    s = load_scenario(
        None,
        overrides=[
            "radar.array.n_elements=16",
            "radar.processing.training_cells=300",  # >= N M + 1 = 257 for 16 x 16
            "radar.modes.fine_scan.n_beams=32",
            "radar.modes.coarse_scan.n_beams=24",
            "targets.1.rcs_class=helicopter",
            "control.masking.budget=0.5",
            "environment.jammers.0.jnr_db=50",
        ],
        seed=42,
    )
    d = Scenario()
    assert s.radar.array.n_elements == 16
    assert s.radar.modes.coarse_scan.n_beams == 24
    assert s.targets[1].rcs_class == "helicopter" and s.targets[0] == d.targets[0]
    assert s.control.masking.budget == 0.5
    assert s.environment.jammers[0].jnr_db == 50.0
    assert s.run.seed == 42 and s.seed == 42
    # nothing else moved
    assert (
        dataclasses.replace(
            s,
            radar=d.radar,
            targets=d.targets,
            control=d.control,
            environment=d.environment,
            run=d.run,
        )
        == d
    )


def test_later_override_wins_and_seed_is_last():
    s = load_scenario(None, overrides=["run.seed=1", "run.seed=2"], seed=3)
    assert s.run.seed == 3
    assert load_scenario(None, overrides=["run.seed=1", "run.seed=2"]).run.seed == 2


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["control.model=paper", "control.paper.chi=5.0", "run.exploration_epochs=0"],
        [
            "environment.clutter.texture_shape=0.8",
            "environment.clutter.n_ambiguities=2",
            "targets.0.rcs_dbsm=3.5",
            "radar.array.phase_errors_deg=" + str([0.5 * k for k in range(8)]),
        ],
        [
            'environment.jammers.0.schedule="intervals"',
            "environment.jammers.0.on_intervals_s=[[0.0, 10.5], [20, 30]]",
        ],
        [
            'description="a=b quote \\" backslash \\\\ tab\\t newline\\n unicode \u00e9\u03c7 \U0001f4e1"',  # noqa: E501
            "name=x.y-z_1",  # a safe file name (a name with '=' or '/' is refused)
        ],
        [
            "environment.clutter.enabled=false",
            "radar.processing.rank=fixed",
            "radar.processing.fixed_rank=24",
        ],
    ],
)
def test_resolved_toml_round_trips(overrides):
    s = load_scenario(None, overrides=overrides, seed=9)
    text = scenario_to_toml(s, header="resolved")
    back = scenario_from_dict(tomllib.loads(text))
    assert back == s
    assert scenario_to_toml(back, header="resolved") == text


def test_round_trip_of_floats_is_exact():
    s = load_scenario(
        None, overrides=["platform.velocity_mps=0.1", "radar.waveform.prf_hz=" + repr(1 / 3 * 1e4)]
    )
    back = scenario_from_dict(tomllib.loads(scenario_to_toml(s)))
    assert back.radar.waveform.prf_hz == 1 / 3 * 1e4


def test_validate_print_round_trips_through_the_cli(tmp_path, capsys):
    assert (
        main(["validate", "--set", "radar.array.element_gain_db=6.0", "--seed", "5", "--print"])
        == 0
    )
    out = capsys.readouterr().out
    f = tmp_path / "resolved.toml"
    f.write_text(out)
    s = load_scenario(f)
    assert s == load_scenario(None, overrides=["radar.array.element_gain_db=6.0"], seed=5)
    assert main(["validate", str(f)]) == 0
    assert capsys.readouterr().out.startswith(f"ok: {f} (scenario 'default', seed 5)")


def test_scenario_from_args_raises_input_error_with_the_report():
    p = argparse.ArgumentParser()
    add_scenario_arguments(p)
    args = p.parse_args(["--set", "platform.altitude_m=-1", "--set", "x=1"])
    with pytest.raises(InputError) as info:
        scenario_from_args(args)
    msg = str(info.value)
    assert msg.startswith("2 problems in the scenario:\n")
    assert "--set: platform.altitude_m = -1.0: must be > 0 and <= 30000 (m)" in msg
    assert "--set: x = 1: unknown key" in msg
    ok = scenario_from_args(p.parse_args(["--seed", "4"]))
    assert ok.seed == 4


def test_sections_build_the_physical_layer_configs():
    s = Scenario()
    arr = s.radar.array.to_config()
    assert isinstance(arr, physical.ArrayConfig) and arr.n_elements == 8
    wf = s.radar.waveform.to_config(s.radar.modes.fine_scan)
    assert isinstance(wf, physical.WaveformConfig)
    assert (wf.n_pulses, wf.peak_power_w, wf.prf_hz) == (16, 50e3, 3000.0)
    assert wf.wavelength_m == pytest.approx(299792458.0 / 3e9, rel=1e-12)
    plat = s.platform.to_config()
    assert isinstance(plat, physical.PlatformConfig) and plat.velocity_mps == 100.0
    clut = s.environment.clutter.to_config(gamma_db=-5.0)
    assert isinstance(clut, physical.ClutterConfig) and clut.gamma_db == -5.0
    # every field of the layer's configs is settable from the scenario
    for cls, section in (
        (physical.ArrayConfig, s.radar.array),
        (physical.PlatformConfig, s.platform),
        (physical.ClutterConfig, s.environment.clutter),
    ):
        assert {f.name for f in dataclasses.fields(cls)} <= {
            f.name for f in dataclasses.fields(section)
        }
    wf_fields = {f.name for f in dataclasses.fields(physical.WaveformConfig)}
    mode_fields = {f.name for f in dataclasses.fields(s.radar.modes.fine_scan)}
    assert wf_fields <= {f.name for f in dataclasses.fields(s.radar.waveform)} | mode_fields


def test_beamwidth_and_region_lookup():
    s = Scenario()
    # 0.886 / (8 * 0.5) rad
    assert s.radar.array.beamwidth_deg == pytest.approx(math.degrees(0.886 / 4), rel=1e-12)
    env = s.environment
    assert env.gamma_db_at(10e3, 45.0) == -30.0  # sea, any azimuth
    assert env.gamma_db_at(50e3, 0.0) == -5.0  # town
    assert env.gamma_db_at(50e3, 45.0) == env.clutter.gamma_db  # outside the town sector


def test_jammer_schedules():
    j = JammerSection("j", (0.0, 5e4, 1e3), 30.0, "intervals", ((0.0, 10.0), (20.0, 30.0)))
    assert [j.is_on(t) for t in (0.0, 9.99, 10.0, 25.0, 30.0)] == [True, True, False, True, False]
    assert JammerSection("k", (0.0, 5e4, 1e3), 30.0).is_on(1e6) is True
    assert JammerSection("m", (0.0, 5e4, 1e3), 30.0, "telegraph").is_on(0.0) is None


def test_docs_match_the_dataclasses():
    assert DOC_PATH.read_text() == scenarios_markdown(), (
        "docs/scenarios.md is stale: run python -m sim.scenario.docs"
    )


def test_docs_list_every_key_of_every_section():
    text = scenarios_markdown()

    def walk(obj, prefix):
        for f in dataclasses.fields(obj):
            yield f"{prefix}{f.name}"
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v) and f.name != "paper":
                yield from walk(v, "")
            if isinstance(v, tuple) and v and dataclasses.is_dataclass(v[0]):
                yield from walk(v[0], "")

    s = load_scenario(None, overrides=["control.model=paper"])
    keys = set(walk(s, ""))
    keys |= {f.name for f in dataclasses.fields(control.PaperModelConfig)}
    for k in keys:
        assert f"| `{k}` |" in text, k


def test_jammer_direction_and_physical_config():
    j = JammerSection("j", (1000.0, 1000.0, 0.0), 30.0)
    az, el = j.direction_deg((0.0, 0.0, 1000.0))
    # 45 deg towards +x from broadside; 1000 m below over sqrt(2) km: atan(-1/sqrt 2)
    assert az == pytest.approx(45.0, abs=1e-12)
    assert el == pytest.approx(math.degrees(math.atan(-1 / math.sqrt(2))), abs=1e-12)
    cfg = j.to_config((0.0, 0.0, 1000.0))
    assert isinstance(cfg, physical.JammerConfig) and cfg.jnr_db == 30.0


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml")), ids=lambda p: p.name)
def test_every_scenario_file_validates(path):
    s = load_scenario(path)
    assert scenario_from_dict(tomllib.loads(scenario_to_toml(s))) == s


def test_logs_written_before_the_new_keys_get_the_behaviour_they_ran_with():
    text = (ROOT / "scenarios" / "default.toml").read_text()
    old = "\n".join(
        ln
        for ln in text.splitlines()
        if not ln.startswith(("dirichlet_prior_mode", "background_search", "track_maintenance"))
    )
    scn = scenario_from_dict(with_legacy_defaults(parse_toml_text(old, "<log>")))
    assert scn.control.dirichlet_prior_mode == "fixed"
    assert scn.run.background_search == "coarse_scan"
    assert scn.run.track_maintenance == "action"
    # an old run made without a raster says so in its run_settings record
    scn = scenario_from_dict(
        with_legacy_defaults(parse_toml_text(old, "<log>"), logged_background="None")
    )
    assert scn.run.background_search == "none"
    # a current document is left as it is
    assert scenario_from_dict(with_legacy_defaults(parse_toml_text(text, "<log>"))) == Scenario()
