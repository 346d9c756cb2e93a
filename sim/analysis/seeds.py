"""One seed per run, one generator per subsystem (DESIGN §2).

Every path (run, study point, replay) draws its randomness from named streams spawned
from the one seed with ``np.random.SeedSequence(seed).spawn(n)``; a stream's name fixes its
position, so adding a subsystem at the end never changes the others' numbers. No two
streams of a path coincide (tests/sim/test_seeds.py).
"""

from __future__ import annotations

import numpy as np

#: the streams of a run and of a study's engine point, in spawn order ("state": the
#: bootstrap of the state selection, sim.analysis.state)
RUN_STREAMS = ("scene", "physics", "policy", "adversary", "posterior", "state")
#: the streams of a study's paper-model point (its world is the paper's model)
PAPER_POINT_STREAMS = ("exploration", "adversary", "posterior")
#: replay's Monte Carlo streams: SeedSequence([seed, REPLAY_ENTROPY, i]), i = position
REPLAY_ENTROPY = 0x7265706C
REPLAY_STREAMS = ("error_curve", "misreading")


def streams(seed: int, names: tuple[str, ...] = RUN_STREAMS) -> dict[str, np.random.Generator]:
    """One generator per name, spawned in order from ``SeedSequence(seed)``."""
    children = np.random.SeedSequence(int(seed)).spawn(len(names))
    return {n: np.random.default_rng(s) for n, s in zip(names, children, strict=True)}


def replay_streams(seed: int) -> dict[str, np.random.Generator]:
    """Replay's generators. They are keyed apart from the run's (the entropy holds
    ``REPLAY_ENTROPY``), so a replay never redraws the numbers of the run it replays;
    the first keeps the key that replay.json files of version 1 were made with."""
    keys = ([int(seed), REPLAY_ENTROPY], [int(seed), REPLAY_ENTROPY, 1])
    return {n: np.random.default_rng(k) for n, k in zip(REPLAY_STREAMS, keys, strict=True)}


#: the STAP plots' Monte Carlo (training draws): SeedSequence([seed, STAP_ENTROPY]), keyed
#: apart from the run's streams so that the plots never redraw a run's numbers
STAP_ENTROPY = 0x73746170


def stap_stream(seed: int) -> np.random.Generator:
    """The generator of :func:`sim.analysis.stap_plots.write_stap` for a seed."""
    return np.random.default_rng([int(seed), STAP_ENTROPY])
