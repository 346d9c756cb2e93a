"""Scene level (issue 16.2): on the default scene (a six-fighter formation, every target in
the others' training cells) the cheap fidelity's fraction of illuminated target-dwells
detected matches the full CPI's, per detector.

Same scenario and seed, warm-up 4 + 10 exploration epochs in each fidelity; two-proportion
z-test at |z| < 3.5 (the target-dwells of a run are not independent, so this binomial
bound is indicative; docs/physical.md gives the 44-epoch numbers). Before the cheap
fidelity modelled the contaminated training cells, Kelly's fractions were 0.57 vs 0.34
(z ~ 18 at this size).
"""

import math

import pytest

from sim import load_scenario
from sim.engine.engine import Engine


def _detected(detector: str, adaptive: str, fidelity: str) -> tuple[int, int]:
    scn = load_scenario(
        "scenarios/default.toml",
        overrides=[
            f'radar.processing.detector="{detector}"',
            f'radar.processing.adaptive="{adaptive}"',
        ],
    )
    recs = []
    eng = Engine(scn, fidelity=fidelity, observers=(recs.append,))
    eng.warm_up(4)
    eng.explore(10)
    dets = [x for r in recs for d in r.result.dwells for x in d.detected]
    return sum(dets), len(dets)


@pytest.mark.slow
@pytest.mark.parametrize(("detector", "adaptive"), [("kelly", "smi"), ("lr-anmf", "low_rank")])
def test_cheap_detection_fraction_matches_the_full_cpi(detector, adaptive):
    k1, n1 = _detected(detector, adaptive, "cheap")
    k2, n2 = _detected(detector, adaptive, "full")
    assert min(n1, n2) > 300  # the formation is illuminated
    p = (k1 + k2) / (n1 + n2)
    z = (k1 / n1 - k2 / n2) / math.sqrt(p * (1 - p) * (1 / n1 + 1 / n2))
    assert abs(z) < 3.5, (k1 / n1, k2 / n2)
