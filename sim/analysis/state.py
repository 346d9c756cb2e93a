r"""The state of the empirical MDP on ``mfrsim run``'s path (``[control.state]``, issue 17).

The exploration runs on a state-free policy (round robin per SINR bin); on its data
:func:`design_state` fixes the state: the SINR bin (the reachable states of
:func:`control.reachable_bins`, the core) times the features of ``[control.state]`` — as
given (``select = "fixed"``, :func:`control.fixed_state`) or chosen among them
(``select = "auto"``, :func:`control.select_state`: Markov tests at 1 % with bootstrap
p-values, blocked-CV deviance, lumping). A lumped state where some action was tried fewer than
``min_pair_visits`` times is merged (repeatedly, the fewest tries first) with the most
alike of its partners by the lumpability test — another state of its SINR core state, or
one that holds its feature level in an adjacent core (:func:`_merge_rectangles`: states
are then rectangles, SINR interval x feature level, and a rare level keeps states of its
own) — so that every (state, action) pair of the MDP has ``min_pair_visits`` transitions
(as the SINR-only MDP's reachable bins do); a product state the exploration never showed
maps to the state holding most of its core's visits.

:class:`StateMap` is the result: epoch records -> states, in bulk for the exploration and
the closed loop (:meth:`StateMap.states`) and online for the engine's closed loop
(:meth:`StateMap.state_after`), with one lookup table, so the radar's controller, the
adversary (who observes the same state) and the predictive checks share one state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import control
from sim.analysis.features import FeatureCuts, raw_features
from sim.engine import EpochRecord

#: level of the Markov tests of the selection (the issue's 1 %)
SELECTION_ALPHA = 0.01
#: lump two states while their homogeneity test gives p >= this
LUMP_ALPHA = 0.05
#: bootstrap sequences of every decision (resolves p = 0.005 < 1 %)
N_SIMS = 199
#: most features the selection adds while the test rejects
MAX_FEATURES = 3
#: how rarely visited SINR bins join the core states (control.reachable_bins): intervals
#: of the grid, so the no-detection floor never shares a state with a far bin
SINR_GROUPS = "adjacent"


@dataclass(frozen=True, eq=False)
class StateMap:
    """Epochs -> states of the empirical MDP (module doc).

    design : the selection's or the fixed state's :class:`control.StateDesign`;
    cuts : how raw features become levels (None: no feature); bin_map : SINR grid bin ->
    core state; table : product state of (core, levels of ``design.features``) -> state;
    state_bin : (X,) the grid bin that represents each state (the reachable bin of its
    core); state_core : (X,) its core state (a state may span adjacent cores at one
    feature level, :func:`_merge_rectangles`: the core holding most of its visits);
    visits : (X,) its exploration visits; markov : the final state's tests (``order``,
    ``previous_action``: asymptotic G tests; ``bootstrap_p``: the parametric-bootstrap p of
    the joint test); core_state : (n_core,) the state holding most of each core's visits
    (the SINR-only projection; unseen products of a core map to it).
    """

    select: str
    design: control.StateDesign
    cuts: FeatureCuts | None
    bin_map: np.ndarray
    table: np.ndarray
    state_bin: np.ndarray
    state_core: np.ndarray
    visits: np.ndarray
    markov: dict[str, Any]
    core_state: np.ndarray

    @property
    def n_states(self) -> int:
        return int(self.table.max()) + 1

    @property
    def features(self) -> tuple[str, ...]:
        return self.design.features

    @property
    def markov_ok(self) -> bool:
        """The final state passes the joint Markov test (bootstrap p >= 1 %)."""
        return bool(self.markov["bootstrap_p"] >= self.design.alpha)

    def _levels(self, raw: dict[str, np.ndarray]) -> list[np.ndarray]:
        if self.cuts is None:
            return []
        lv = self.cuts.levels(raw)
        return [lv[f][0] for f in self.features]

    def states(self, bins: np.ndarray, raw: dict[str, np.ndarray]) -> np.ndarray:
        """(n+1,) states of SINR bins ``bins`` (n+1,) with features ``raw`` (``raw_of``)."""
        core = self.bin_map[np.asarray(bins, dtype=int)]
        feats = dict(zip(self.features, self._levels(raw), strict=True))
        return self.table[self.design.product(core, feats)]

    def state_after(self, prev: EpochRecord | None, rec: EpochRecord) -> int:
        """The state x_{k+1} after epoch ``rec`` (``prev`` the epoch before it): online."""
        raw = raw_features([rec] if prev is None else [prev, rec])
        raw = {k: v[-1:] for k, v in raw.items()}
        return int(self.states(np.array([rec.next_bin]), raw)[0])

    @property
    def biggest(self) -> np.ndarray:
        """(n_core,) the state holding most of each core (SINR) state's visits."""
        return self.core_state

    def to_dict(self) -> dict[str, Any]:
        return {
            "select": self.select,
            "features": list(self.features),
            "n_states": self.n_states,
            "markov_ok": self.markov_ok,
            "markov": self.markov,
            "state_bin": self.state_bin.tolist(),
            "state_core": self.state_core.tolist(),
            "visits": self.visits.tolist(),
            "table": self.table.tolist(),
            "core_bin_map": self.bin_map.tolist(),
            "core_state": self.core_state.tolist(),
            "cuts": None if self.cuts is None else self.cuts.to_dict(),
            "design": self.design.to_dict(),
        }


def _merge_rectangles(
    x: np.ndarray,
    actions: np.ndarray,
    lump: np.ndarray,
    n_core: int,
    n_actions: int,
    threshold: int,
) -> np.ndarray:
    """(B,) lumped state -> final state, so that every (final state, action) pair was tried
    ``threshold`` times in the transitions of ``x`` (lumped states x_0..x_n; ``lump`` the
    product state (core, levels) -> lumped state of :class:`control.StateDesign`).

    While some state is short, the one with the fewest tries (then the fewest visits)
    merges with the partner whose next-state law is most alike (largest p of the
    homogeneity G test into the current states, summed over the actions:
    :func:`control.homogeneity_p`, the lumpability test of :func:`control.lump_states`).
    The partners are the states that hold one of its feature levels in an adjacent core
    state (a rectangle: SINR interval x level, as :func:`control.reachable_bins` joins
    adjacent SINR bins), so a rare level keeps states of its own over a wider SINR
    interval instead of being folded into its bin's biggest state; only where its level
    has no other state left, the states of its own SINR core state (the level folded
    away). -1: a
    lumped state with no transition (the caller maps it). Final states are numbered by
    their lowest core, then their first lumped state."""
    B = int(lump.max()) + 1
    width = lump.size // n_core
    cells = [set() for _ in range(B)]  # (core, level code) of each lumped state's products
    for p in np.flatnonzero(lump >= 0):
        cells[lump[p]].add((int(p // width), int(p % width)))
    group = np.arange(B)
    src, nxt, a = x[:-1], x[1:], np.asarray(actions[:-1], dtype=int)
    alive = np.bincount(src, minlength=B) > 0
    stuck: set[frozenset] = set()  # short states with no partner: skipped, not the end
    while True:
        G = int(group.max()) + 1
        N = np.zeros((G, n_actions, G))
        np.add.at(N, (group[src], a, group[nxt]), 1)
        pairs = N.sum(axis=2)
        live = [g for g in range(G) if pairs[g].sum() > 0]
        short = [
            g
            for g in live
            if pairs[g].min() < threshold
            and frozenset(np.flatnonzero(group == g).tolist()) not in stuck
        ]
        if not short or len(live) < 2:
            break
        g = min(short, key=lambda i: (pairs[i].min(), pairs[i].sum(), i))
        mine = set().union(*(cells[b] for b in np.flatnonzero(group == g)))
        cores = {c for c, _ in mine}
        near = {(c + d, lv) for c, lv in mine for d in (-1, 1)}

        theirs = {h: set().union(*(cells[b] for b in np.flatnonzero(group == h))) for h in live}
        rect = [h for h in live if h != g and theirs[h] & near]
        fold = [h for h in live if h != g and any(c in cores for c, _ in theirs[h])]
        cand = rect or fold  # a level is folded away only where it holds no neighbour
        if not cand:
            stuck.add(frozenset(np.flatnonzero(group == g).tolist()))
            continue
        best = max(cand, key=lambda h: (control.homogeneity_p(N[g], N[h]), pairs[h].sum()))
        lo, hi = min(g, best), max(g, best)
        group[group == hi] = lo
        group[group > hi] -= 1
    low_core = [
        min(c for b in np.flatnonzero(group == k) for c, _ in cells[b])
        for k in range(int(group.max()) + 1)
    ]
    used = sorted(set(group[alive].tolist()), key=lambda k: (low_core[k], k))
    relabel = np.full(int(group.max()) + 1, -1)
    relabel[used] = np.arange(len(used))
    out = relabel[group]
    out[~alive] = -1
    return out


def design_state(
    bins: np.ndarray,
    actions: np.ndarray,
    raw: dict[str, np.ndarray],
    state_section,
    *,
    n_bins: int,
    action_labels: tuple[str, ...],
    min_pair_visits: int,
    rng: np.random.Generator,
) -> StateMap:
    """The state of ``[control.state]`` (``state_section``) from the exploration: SINR bins
    ``bins`` (n+1,), actions (n+1,), features ``raw`` (``raw_of``); the bootstrap
    draws from ``rng``."""
    bins = np.asarray(bins, dtype=int)
    actions = np.asarray(actions, dtype=int)
    U = len(action_labels)
    pair_visits = np.zeros((n_bins, U), dtype=int)  # every (group, action) gets its tries
    np.add.at(pair_visits, (bins[:-1], actions[:-1]), 1)
    reach, bin_map = control.reachable_bins(pair_visits, U, min_pair_visits, rule=SINR_GROUPS)
    core = bin_map[bins]
    n_core = int(reach.size)
    names = tuple(state_section.features)
    cuts = None
    feats: list[control.Feature] = []
    if names:
        cuts = FeatureCuts.fit({k: v[1:] for k, v in raw.items()}, action_labels, bin_map)
        lv = cuts.levels(raw)
        feats = [control.Feature(n, lv[n][0], lv[n][1]) for n in names]
    kw = dict(alpha=SELECTION_ALPHA, rng=rng, n_sims=N_SIMS)
    if state_section.select == "auto":
        design = control.select_state(
            core, actions, n_core, U, feats, lump_alpha=LUMP_ALPHA, max_features=MAX_FEATURES, **kw
        )
    else:
        design = control.fixed_state(core, actions, n_core, U, feats, **kw)
    chosen = {f.name: f.labels for f in feats if f.name in design.features}
    lumped = design.labels(core, chosen)
    to_final = _merge_rectangles(lumped, actions, design.lump, n_core, U, min_pair_visits)
    # the last state enters no transition: a block seen only there joins its core's biggest
    table = np.full(design.lump.size, -1)
    seen = design.lump >= 0
    table[seen] = to_final[design.lump[seen]]
    prod = design.product(core, chosen)
    X = int(table.max()) + 1
    width = design.lump.size // n_core
    held = np.zeros((n_core, X), dtype=int)  # exploration visits of (core, final state)
    ok = table[prod[:-1]] >= 0
    np.add.at(held, (core[:-1][ok], table[prod[:-1]][ok]), 1)
    core_state = held.argmax(axis=1)  # the state holding most of each core's visits
    for c in range(n_core):  # unseen products (and blocks with no transition)
        blk = table[c * width : (c + 1) * width]
        blk[blk < 0] = core_state[c]
    states = table[prod]
    visits = np.bincount(states[:-1], minlength=X)
    core_of_state = held.argmax(axis=0)  # the core holding most of each state's visits
    state_bin = reach[core_of_state]
    prev_u = np.concatenate([[0], actions[:-1]])
    tests = {
        "order": control.markov_order_test(states, actions, X, U),
        "previous_action": control.markov_order_test(
            states, actions, X, U, previous=prev_u, n_previous=U
        ),
    }
    boot = (
        design.p_value
        if np.array_equal(states, design.labels(core, chosen))
        else control.bootstrap_p_value(states, actions, X, U, n_sims=N_SIMS, rng=rng)
    )
    joint = control.joint_test(states, actions, X, U)
    markov = {
        "order": tests["order"].to_dict(),
        "previous_action": tests["previous_action"].to_dict(),
        "joint": joint.to_dict(),
        "bootstrap_p": float(boot),
        "n_sims": N_SIMS,
        "alpha": SELECTION_ALPHA,
    }
    return StateMap(
        state_section.select,
        design,
        cuts,
        bin_map,
        table,
        state_bin,
        core_of_state,
        visits,
        markov,
        core_state,
    )
