r"""A Markov state chosen from the data (DESIGN §2, §5: the state must be Markov).

The SINR bin s_k stays the core of the state (eq:Cost needs rho); on a moving scene it is
not Markov by itself (target ranges drift, the track table remembers), so it is extended
by the smallest set of radar-observable *features* f_k — categorical labels the radar
knows at epoch k (range class of its tracks, closing/opening, confirmed-track count, a
jamming indicator it measures, its previous bin or mode class) — that makes the joint
state x_k = (s_k, f_k) first-order Markov under the actions:

1. **forward selection** (:func:`select_state`). While the Markov test of the current state
   rejects at ``alpha`` — the G test of P(x_{k+1} | x_k, u_k) against
   P(x_{k+1} | x_{k-1}, u_{k-1}, x_k, u_k), i.e. order 1 against order 2 and, jointly,
   the previous action (:func:`control.markov_order_test` with h_k = (x_{k-1}, u_{k-1})) —
   add the candidate that most lowers the blocked cross-validated deviance of the *next
   SINR bin* given (x_k, u_k) (:func:`core_cv_deviance`; ``criterion = "bic"``: the BIC
   -2 sum_k log p_hat(s_{k+1} | x_k, u_k) + d log n, d = (J - 1) per observed context).
   Every candidate predicts the same data, so the scores compare across state spaces of
   different size. Stop when the test passes, no candidate lowers the score, or
   ``max_features`` are in. The BIC's d log n charges 7.6 per free probability at
   n = 2000, far more than a 1 % test does (about 1 per dof plus 2.3 sd), so a BIC
   selection stops while the test it serves still rejects; the CV deviance charges a
   state only for what its sparser contexts lose on held-out data.
2. **lumping** (:func:`lump_states`): within each SINR bin, merge feature levels whose rows
   are indistinguishable. For two states a, b the statistic is the G test of homogeneity of
   their next-state distributions into the current blocks, summed over the actions both
   were tried under; the most similar pair (largest p) is merged while p >= ``lump_alpha``,
   and the blocks are recomputed after each merge (strong lumpability, Kemeny & Snell 1960
   §6.3: every state of a block has the same probability of entering each block).
3. The Markov test of the lumped state is reported; when it still rejects, the design says
   so (``markov_ok`` False) and callers must say it loudly rather than use the model
   silently.

Features are given as :class:`Feature` (labels for x_0..x_n, aligned with the states).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from .markov import MarkovPower, MarkovTest, bootstrap_p_value, joint_test, markov_power


@dataclass(frozen=True)
class Feature:
    """A categorical label per epoch: ``labels`` (n+1,) in 0..n_levels-1, for x_0..x_n."""

    name: str
    labels: np.ndarray
    n_levels: int

    def __post_init__(self) -> None:
        lab = np.asarray(self.labels)
        if lab.ndim != 1 or (lab.size and (lab.min() < 0 or lab.max() >= self.n_levels)):
            raise ValueError(
                f"Feature {self.name!r}: labels must be 1-D in 0..{self.n_levels - 1}, got "
                f"shape {lab.shape}, range {lab.min() if lab.size else '-'}.."
                f"{lab.max() if lab.size else '-'}"
            )


@dataclass(frozen=True)
class SelectionStep:
    """One round of the forward selection: the test of the state before it (``p_value``: the
    one the decision used, bootstrap or asymptotic), the ``criterion``'s score of the state
    before it (``score_current``; lower is better) and with each remaining candidate
    (``score``), and what was added (None: the round stopped the selection, ``reason`` says
    why)."""

    features: tuple[str, ...]
    test: MarkovTest
    p_value: float
    score_current: float
    score: dict[str, float]
    added: str | None
    reason: str
    criterion: str = "cv"

    def to_dict(self) -> dict:
        return {
            "features": list(self.features),
            "markov_test": self.test.to_dict(),
            "p_value": self.p_value,
            "criterion": self.criterion,
            "score_current": self.score_current,
            "score_with": dict(self.score),
            "added": self.added,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class StateDesign:
    """The chosen state: SINR bin x the ``features`` (``levels`` each), product states
    mapped to ``n_states`` lumped states by ``lump`` (-1: never observed).

    steps : the forward selection, round by round; merges : the lumping, (stage, a, b, p)
    per merge (:func:`lump_states`); test : the Markov test of the
    final state, ``p_value`` the one used (bootstrap or asymptotic); markov_ok : p_value >=
    alpha; power : the final test's power against
    the second-order model fitted to the same data (:func:`control.markov_power`; None
    when not asked for) — a pass is evidence only where it is high.
    """

    n_core: int
    features: tuple[str, ...]
    levels: tuple[int, ...]
    lump: np.ndarray
    n_states: int
    alpha: float
    test: MarkovTest
    p_value: float
    steps: tuple[SelectionStep, ...] = ()
    merges: tuple[tuple[str, int, int, float], ...] = ()
    candidates: tuple[str, ...] = field(default=())
    power: MarkovPower | None = None

    @property
    def markov_ok(self) -> bool:
        return bool(self.p_value >= self.alpha)

    def product(self, core: np.ndarray, features: Mapping[str, np.ndarray]) -> np.ndarray:
        """Product-state label of (s_k, f_k) (mixed radix, the SINR bin most significant)."""
        return _product(core, [np.asarray(features[f]) for f in self.features], self.levels)

    def labels(self, core: np.ndarray, features: Mapping[str, np.ndarray]) -> np.ndarray:
        """Lumped state of every epoch; -1 where the product state was never observed."""
        return self.lump[self.product(core, features)]

    def core_of_state(self) -> np.ndarray:
        """(n_states,) the SINR bin of each lumped state (lumping never crosses bins)."""
        width = int(np.prod(self.levels)) if self.levels else 1
        out = np.full(self.n_states, -1)
        for p, x in enumerate(self.lump):
            if x >= 0:
                out[x] = p // width
        return out

    def to_dict(self) -> dict:
        return {
            "core": "sinr_bin",
            "n_core": self.n_core,
            "features": list(self.features),
            "levels": list(self.levels),
            "candidates": list(self.candidates),
            "n_states": self.n_states,
            "lump": self.lump.tolist(),
            "state_core_bin": self.core_of_state().tolist(),
            "alpha": self.alpha,
            "markov_test": self.test.to_dict(),
            "p_value": self.p_value,
            "markov_ok": self.markov_ok,
            "markov_test_power": None if self.power is None else self.power.to_dict(),
            "selection": [s.to_dict() for s in self.steps],
            "merges": [list(m) for m in self.merges],
        }


def _product(core: np.ndarray, feats: Sequence[np.ndarray], levels: Sequence[int]) -> np.ndarray:
    x = np.asarray(core, dtype=int).copy()
    for lab, n in zip(feats, levels, strict=True):
        x = x * int(n) + np.asarray(lab, dtype=int)
    return x


def core_bic(states: np.ndarray, actions: np.ndarray, core: np.ndarray, n_actions: int) -> float:
    """BIC of s_{k+1} given (x_k, u_k), multinomial per observed context (module doc)."""
    x, a, s = (np.asarray(v, dtype=int) for v in (states, actions, core))
    ctx = x[:-1] * n_actions + a[:-1]
    _, ctx = np.unique(ctx, return_inverse=True)
    _, nxt = np.unique(s[1:], return_inverse=True)
    N = np.zeros((ctx.max() + 1, nxt.max() + 1))
    np.add.at(N, (ctx, nxt), 1)
    n_ctx = N.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        loglik = float(np.sum(np.where(N > 0, N * np.log(N / n_ctx), 0.0)))
    d = N.shape[0] * (N.shape[1] - 1)
    return -2.0 * loglik + d * np.log(ctx.size)


def core_cv_deviance(
    states: np.ndarray,
    actions: np.ndarray,
    core: np.ndarray,
    n_actions: int,
    *,
    n_folds: int = 5,
    prior: float = 0.5,
) -> float:
    """Blocked cross-validated deviance of s_{k+1} given (x_k, u_k): -2 sum over the
    transitions of log p(s_{k+1} | x_k, u_k), each predicted from the other ``n_folds`` - 1
    contiguous blocks of the sequence (blocks keep the serial dependence inside the training
    data) by the posterior mean under a symmetric Dirichlet(``prior``) on the J observed
    bins (Jeffreys' 1/2 by default; an unseen context predicts uniformly). It charges a
    state for the sparseness of its contexts on held-out data, not by the d log n of the
    BIC (far harsher than a 1 % test at these lengths, so a BIC selection stops while the
    test still rejects)."""
    x, a, s = (np.asarray(v, dtype=int) for v in (states, actions, core))
    if n_folds < 2 or x.size - 1 < n_folds:
        raise ValueError(f"core_cv_deviance: n_folds = {n_folds!r} for {x.size - 1} transitions")
    ctx = x[:-1] * n_actions + a[:-1]
    _, ctx = np.unique(ctx, return_inverse=True)
    _, nxt = np.unique(s[1:], return_inverse=True)
    C, J = int(ctx.max()) + 1, int(nxt.max()) + 1
    fold = np.arange(ctx.size) * n_folds // ctx.size
    N = np.zeros((n_folds, C, J))
    np.add.at(N, (fold, ctx, nxt), 1)
    train = N.sum(axis=0)[None] - N  # (F, C, J): counts of every block but the held-out one
    p = (train + prior) / (train.sum(axis=2, keepdims=True) + J * prior)
    return -2.0 * float(np.sum(N * np.log(p)))


def select_state(
    core: np.ndarray,
    actions: np.ndarray,
    n_core: int,
    n_actions: int,
    candidates: Sequence[Feature],
    *,
    alpha: float = 0.01,
    max_features: int = 3,
    lump_alpha: float = 0.05,
    rng: np.random.Generator | None = None,
    n_sims: int = 199,
    criterion: str = "cv",
) -> StateDesign:
    """Forward selection of features, then lumping (module doc).

    core : (n+1,) SINR bins s_0..s_n; actions : (n+1,) u_0..u_n (u_n enters no transition);
    candidates : the features to choose from, each aligned with ``core``.
    alpha : level of the Markov test; lump_alpha : merge two states while their homogeneity
    test's p-value is at least this.
    criterion : "cv" (the default: :func:`core_cv_deviance`) or "bic" (:func:`core_bic`),
    the score of the next SINR bin a candidate must lower to be added.
    rng : when given, every decision uses the parametric-bootstrap p-value
    (:func:`control.bootstrap_p_value`, ``n_sims`` sequences; the chi^2 approximation is
    liberal on the sparse tables of product states) and the final test's power is
    estimated (:func:`control.markov_power`); without it, the asymptotic p-values.
    """
    core = np.asarray(core, dtype=int)
    actions = np.asarray(actions, dtype=int)
    if core.shape != actions.shape or core.ndim != 1 or core.size < 3:
        raise ValueError(
            f"select_state: core and actions must be 1-D of one length >= 3, got "
            f"{core.shape}, {actions.shape}"
        )
    by_name = {}
    for f in candidates:
        if np.asarray(f.labels).shape != core.shape:
            raise ValueError(
                f"select_state: feature {f.name!r} has shape {np.asarray(f.labels).shape}, "
                f"the states {core.shape}"
            )
        if f.name in by_name:
            raise ValueError(f"select_state: feature name {f.name!r} given twice")
        by_name[f.name] = f
    if not 0 < alpha < 1 or not 0 < lump_alpha < 1:
        raise ValueError(
            f"select_state: alpha = {alpha!r}, lump_alpha = {lump_alpha!r} not in (0, 1)"
        )

    if rng is not None and (n_sims + 1) * alpha < 2:
        raise ValueError(
            f"select_state: n_sims = {n_sims!r} bootstrap sequences cannot resolve alpha = "
            f"{alpha!r} (the smallest p-value is 1 / (n_sims + 1)); need n_sims >= "
            f"{int(np.ceil(2 / alpha)) - 1}"
        )
    if criterion not in ("cv", "bic"):
        raise ValueError(f"select_state: criterion = {criterion!r} not 'cv' or 'bic'")
    if max_features < 0:
        raise ValueError(f"select_state: max_features = {max_features!r} must be >= 0")
    label = "CV deviance" if criterion == "cv" else "BIC"

    def score(x: np.ndarray) -> float:
        if criterion == "cv":
            return core_cv_deviance(x, actions, core, n_actions)
        return core_bic(x, actions, core, n_actions)

    chosen: list[str] = []
    steps: list[SelectionStep] = []

    def state_of(names: Sequence[str]) -> tuple[np.ndarray, int]:
        levels = [by_name[n].n_levels for n in names]
        x = _product(core, [by_name[n].labels for n in names], levels)
        return x, n_core * int(np.prod(levels)) if levels else n_core

    def p_of(x: np.ndarray, nx: int, test: MarkovTest) -> float:
        if rng is None:
            return test.p_value
        return bootstrap_p_value(x, actions, nx, n_actions, n_sims=n_sims, rng=rng)

    while True:
        x, nx = state_of(chosen)
        test = joint_test(x, actions, nx, n_actions)
        p = p_of(x, nx, test)
        now = score(x)
        rest = [n for n in by_name if n not in chosen]
        scores = {n: score(state_of([*chosen, n])[0]) for n in rest}
        if p >= alpha:
            reason = f"Markov test passes (p = {p:.3g} >= {alpha:g})"
        elif len(chosen) >= max_features:
            reason = f"max_features = {max_features} reached; the test still rejects"
        elif not rest or min(scores.values()) >= now:
            reason = f"no candidate lowers the {label}; the test still rejects"
        else:
            best = min(scores, key=scores.get)
            why = f"lowest {label}"
            steps.append(SelectionStep(tuple(chosen), test, p, now, scores, best, why, criterion))
            chosen.append(best)
            continue
        steps.append(SelectionStep(tuple(chosen), test, p, now, scores, None, reason, criterion))
        break

    return _finish(
        core,
        actions,
        n_core,
        n_actions,
        [by_name[n] for n in chosen],
        alpha=alpha,
        lump_alpha=lump_alpha,
        rng=rng,
        n_sims=n_sims,
        steps=tuple(steps),
        candidates=tuple(by_name),
    )


def fixed_state(
    core: np.ndarray,
    actions: np.ndarray,
    n_core: int,
    n_actions: int,
    features: Sequence[Feature],
    *,
    alpha: float = 0.01,
    lump_alpha: float | None = None,
    rng: np.random.Generator | None = None,
    n_sims: int = 199,
) -> StateDesign:
    """The state SINR bin x ``features`` as given (no selection; a scenario that fixes the
    state, e.g. the paper's SINR-only state with no feature), its Markov test (bootstrap
    with ``rng``, as :func:`select_state`) and power; lumped only if ``lump_alpha`` is
    given (else every observed product state is its own state)."""
    core = np.asarray(core, dtype=int)
    actions = np.asarray(actions, dtype=int)
    if core.shape != actions.shape or core.ndim != 1 or core.size < 3:
        raise ValueError(
            f"fixed_state: core and actions must be 1-D of one length >= 3, got "
            f"{core.shape}, {actions.shape}"
        )
    return _finish(
        core,
        actions,
        n_core,
        n_actions,
        list(features),
        alpha=alpha,
        lump_alpha=lump_alpha,
        rng=rng,
        n_sims=n_sims,
        steps=(),
        candidates=tuple(f.name for f in features),
    )


def _finish(
    core, actions, n_core, n_actions, feats, *, alpha, lump_alpha, rng, n_sims, steps, candidates
) -> StateDesign:
    """Lump the product state of ``feats``, test it (bootstrap p with ``rng``) and its power."""
    levels = tuple(f.n_levels for f in feats)
    x = _product(core, [f.labels for f in feats], levels)
    if lump_alpha is None:
        n_prod = n_core * int(np.prod(levels)) if levels else n_core
        lump = np.full(n_prod, -1)
        seen = np.unique(x)
        lump[seen] = np.arange(seen.size)
        merges: list = []
    else:
        lump, merges = lump_states(x, actions, n_core, levels, n_actions, alpha=lump_alpha)
    states = lump[x]
    n_states = int(lump.max()) + 1
    final_test = joint_test(states, actions, n_states, n_actions)
    final_p = final_test.p_value
    power = None
    if rng is not None:
        final_p = bootstrap_p_value(states, actions, n_states, n_actions, n_sims=n_sims, rng=rng)
        power = markov_power(
            states, actions, n_states, n_actions, alpha=alpha, n_sims=n_sims, rng=rng
        )
    return StateDesign(
        n_core=n_core,
        features=tuple(f.name for f in feats),
        levels=levels,
        lump=lump,
        n_states=n_states,
        alpha=alpha,
        test=final_test,
        p_value=final_p,
        steps=steps,
        merges=tuple(merges),
        candidates=candidates,
        power=power,
    )


def _homogeneity(Na: np.ndarray, Nb: np.ndarray) -> tuple[float, int]:
    """G and dof of "rows a and b have the same next-block law", summed over the actions
    both were tried under (Na, Nb: (U, B) counts)."""
    G, dof = 0.0, 0
    for ra, rb in zip(Na, Nb, strict=True):
        if ra.sum() == 0 or rb.sum() == 0:
            continue
        T = np.vstack([ra, rb])
        T = T[:, T.sum(axis=0) > 0]
        if T.shape[1] < 2:
            continue
        E = T.sum(axis=1, keepdims=True) * T.sum(axis=0, keepdims=True) / T.sum()
        with np.errstate(divide="ignore", invalid="ignore"):
            G += 2.0 * float(np.sum(np.where(T > 0, T * np.log(T / E), 0.0)))
        dof += T.shape[1] - 1
    return G, dof


def _p_value(G: float, dof: int) -> float:
    return float(stats.chi2.sf(G, dof)) if dof > 0 else 1.0


def homogeneity_p(Na: np.ndarray, Nb: np.ndarray) -> float:
    """p-value of the G test "rows a and b have the same next-state law" (the lumpability
    test of :func:`lump_states`), summed over the actions both were tried under; Na, Nb:
    (U, B) next-state counts of the two rows (1.0 when no action gives a comparison)."""
    return _p_value(*_homogeneity(np.asarray(Na, dtype=float), np.asarray(Nb, dtype=float)))


def lump_states(
    states: np.ndarray,
    actions: np.ndarray,
    n_core: int,
    levels: Sequence[int],
    n_actions: int,
    *,
    alpha: float = 0.05,
) -> tuple[np.ndarray, list[tuple[str, int, int, float]]]:
    """Lump the product states (SINR bin x features of ``levels``; labels as
    :meth:`StateDesign.product`) while rows are statistically indistinguishable, never
    across SINR bins (module doc, step 2), in two stages:

    1. *levels*: two levels of one feature merged in every bin at once — a slow feature's
       levels keep to themselves (the chain stays at its level), so two equivalent levels
       are lumpable only together, never state by state; tested by the homogeneity G test
       of the rows (s, .., l1, ..) against (s, .., l2, ..) into the merged partition,
       summed over bins, other features and actions;
    2. *states*: two blocks of one bin merged, tested into the current partition.

    Returns (lump (n_product,) -> block, -1 where never observed; the merges as
    (stage, first member of a, first member of b, p))."""
    x, a = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    levels = tuple(int(v) for v in levels)
    n_prod = n_core * int(np.prod(levels)) if levels else n_core
    seen = np.zeros(n_prod, dtype=bool)
    seen[x] = True
    digits = np.array(np.unravel_index(np.arange(n_prod), (n_core, *levels))).T  # (P, 1+F)
    maps = [np.arange(n) for n in levels]
    merges: list[tuple[str, int, int, float]] = []

    def partition(ms) -> np.ndarray:
        d = digits.copy()
        for f, m in enumerate(ms):
            d[:, 1 + f] = m[d[:, 1 + f]]
        _, blk = np.unique(d[seen], axis=0, return_inverse=True)
        out = np.full(n_prod, -1)
        out[seen] = blk.ravel()
        return out

    while True:  # stage 1: levels of a feature
        best = None
        frm = partition(maps)  # the rows compared: blocks of the current partition
        for f, m in enumerate(maps):
            groups = np.unique(m)
            for gi in range(groups.size):
                for gj in range(gi + 1, groups.size):
                    g1, g2 = groups[gi], groups[gj]
                    trial = [mm.copy() for mm in maps]
                    trial[f][m == g2] = g1
                    N = _counts_between(frm, partition(trial), x, a, n_actions)
                    G, dof = 0.0, 0
                    for b1 in np.unique(frm[seen & (m[digits[:, 1 + f]] == g1)]):
                        rep = digits[np.flatnonzero(frm == b1)[0]].copy()
                        rep[1 + f] = np.flatnonzero(m == g2)[0]
                        p2 = np.ravel_multi_index(tuple(rep), (n_core, *levels))
                        if frm[p2] < 0:
                            continue
                        g, df = _homogeneity(N[b1], N[frm[p2]])
                        G, dof = G + g, dof + df
                    p = _p_value(G, dof)
                    if p >= alpha and (best is None or p > best[3]):
                        best = (f, g1, g2, p)
        if best is None:
            break
        f, g1, g2, p = best
        merges.append((f"level:{f}", int(g1), int(g2), p))
        maps[f][maps[f] == g2] = g1

    block = partition(maps)
    width = n_prod // n_core
    while True:  # stage 2: states of one bin
        N = _counts_between(block, block, x, a, n_actions)
        B = N.shape[0]
        first = np.array([int(np.flatnonzero(block == b)[0]) for b in range(B)])
        core = first // width
        best = None
        for i in range(B):
            for j in range(i + 1, B):
                if core[i] != core[j]:
                    continue
                p = _p_value(*_homogeneity(N[i], N[j]))
                if p >= alpha and (best is None or p > best[2]):
                    best = (i, j, p)
        if best is None:
            return block, merges
        i, j, p = best
        merges.append(("state", int(first[i]), int(first[j]), p))
        block[block == j] = i
        block[block > j] -= 1


def _counts_between(frm, into, x, a, n_actions) -> np.ndarray:
    """(B_from, U, B_into) transition counts from the blocks of ``frm`` into those of ``into``."""
    N = np.zeros((int(frm.max()) + 1, n_actions, int(into.max()) + 1))
    np.add.at(N, (frm[x[:-1]], a[:-1], into[x[1:]]), 1)
    return N
