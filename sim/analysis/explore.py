r"""Step 1 of the pipeline: the engine explores, and its epochs become the arrays of the
empirical MDP (DESIGN §2: every action tried in every reachable state).

:func:`explore` runs the warm-up (the actions in turn, ``2 |U|`` epochs by default: the
track table fills and x_0 is set) and then ``run.exploration_epochs`` exploration epochs
under ``run.exploration``; :class:`Transitions` holds (x_k, u_k, rho_k, C_u,k) in the form
:func:`control.estimate_empirical_mdp` takes, whether the epochs come from the engine or
from a replayed log.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

import control
from sim.analysis.features import raw_of
from sim.engine import Engine, EpochRecord

Tick = Callable[[], None] | None


@dataclass(frozen=True)
class Transitions:
    """A state-action sequence on the SINR bins.

    bins : (n+1,) int, bin of x_0..x_n (x_{k+1} the bin of epoch k's rho_k)
    actions : (n+1,) int, u_0..u_n; u_n labels the last state only (it enters no
        transition): ``last_action="zero"`` sets it to 0 (the exploration, as ``mfrsim run``
        logs it), ``"repeat"`` to u_{n-1} (the closed loop, which the adversary watches)
    sinr_db : (n,) rho_k [dB]; resource_cost : (n,) C_u,k of epoch k
    raw : (n+1,) raw candidate features of x_0..x_n (:func:`sim.analysis.features.raw_of`),
        None where the epochs' tracks and dwells are not at hand (columns of a log)
    """

    bins: np.ndarray
    actions: np.ndarray
    sinr_db: np.ndarray
    resource_cost: np.ndarray
    raw: dict[str, np.ndarray] | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_records(
        cls,
        records: Sequence[EpochRecord],
        *,
        last_action: str = "zero",
        prev: Sequence[EpochRecord] = (),
    ) -> Transitions:
        """The transitions of a phase from its epoch records (in order); ``prev`` the epochs
        before the first (x_0's features; :func:`sim.analysis.features.raw_of`)."""
        if not records:
            raise ValueError("Transitions.from_records: no epoch")
        tr = cls.from_columns(
            np.array([r.state_bin for r in records]),
            np.array([r.action for r in records]),
            np.array([r.next_bin for r in records]),
            np.array([r.sinr_db for r in records]),
            np.array([r.resource_cost for r in records]),
            last_action=last_action,
        )
        return dataclasses.replace(tr, raw=raw_of(records, prev))

    @classmethod
    def from_columns(
        cls,
        state: np.ndarray,
        action: np.ndarray,
        next_state: np.ndarray,
        sinr_db: np.ndarray,
        resource_cost: np.ndarray,
        *,
        last_action: str = "zero",
    ) -> Transitions:
        """From per-epoch columns (x_k, u_k, x_{k+1}, rho_k, C_u,k), k = 0..n-1."""
        if last_action not in ("zero", "repeat"):
            raise ValueError(f"last_action = {last_action!r} not 'zero' or 'repeat'")
        state = np.asarray(state, dtype=int)
        action = np.asarray(action, dtype=int)
        return cls(
            np.append(state, np.asarray(next_state, dtype=int)[-1]),
            np.append(action, action[-1] if last_action == "repeat" else 0),
            np.asarray(sinr_db, dtype=float),
            np.asarray(resource_cost, dtype=float),
        )

    @property
    def n(self) -> int:
        return int(self.bins.size - 1)

    def costs(self, chi: float) -> np.ndarray:
        """(n,) the epochs' costs C_rho(rho_k) C_u,k (eq:Cost on the measured SINR)."""
        return control.c_rho(self.sinr_db, chi) * self.resource_cost


def explore(
    engine: Engine, *, warmup_epochs: int | None = None, warmup_tick: Tick = None, tick: Tick = None
) -> list[EpochRecord]:
    """Warm-up (``2 |U|`` epochs unless given) then the scenario's exploration epochs;
    returns the exploration epochs' records."""
    scn = engine.scenario
    n_warm = 2 * engine.n_actions if warmup_epochs is None else int(warmup_epochs)
    engine.warm_up(n_warm, progress=warmup_tick)
    return engine.explore(scn.run.exploration_epochs, rule=scn.run.exploration, progress=tick)
