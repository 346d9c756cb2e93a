"""One seed per run, one generator per subsystem: no two streams of a path coincide."""

from pathlib import Path

import numpy as np
import pytest

from sim import load_scenario
from sim.analysis.seeds import (
    PAPER_POINT_STREAMS,
    RUN_STREAMS,
    replay_streams,
    streams,
)
from sim.engine import Engine

SMALL = Path(__file__).resolve().parents[2] / "scenarios" / "test-small.toml"


def _first_draws(gens: dict[str, np.random.Generator]) -> dict[str, tuple[int, ...]]:
    return {n: tuple(g.integers(2**63, size=4).tolist()) for n, g in gens.items()}


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_streams_of_run_study_and_replay_paths_are_distinct(seed):
    # the run and the study's engine point share RUN_STREAMS; replay works on the run's seed
    run_path = _first_draws(streams(seed)) | {
        f"replay.{k}": v for k, v in _first_draws(replay_streams(seed)).items()
    }
    assert len(set(run_path.values())) == len(run_path) == len(RUN_STREAMS) + 2
    paper = _first_draws(streams(seed, PAPER_POINT_STREAMS))
    assert len(set(paper.values())) == len(PAPER_POINT_STREAMS)


def test_the_engine_draws_from_the_named_streams_of_its_seed():
    scn = load_scenario(SMALL, seed=7)
    eng = Engine(scn)
    assert tuple(eng.rng) == RUN_STREAMS
    untouched = [n for n in RUN_STREAMS if n != "scene"]  # the scene draws while it is built
    ref = streams(7)
    assert _first_draws({n: eng.rng[n] for n in untouched}) == _first_draws(
        {n: ref[n] for n in untouched}
    )
    # adding a stream at the end leaves the others' numbers alone
    more = streams(7, (*RUN_STREAMS, "extra"))
    assert _first_draws({n: more[n] for n in RUN_STREAMS}) == _first_draws(streams(7))
