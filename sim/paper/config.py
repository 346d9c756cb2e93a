"""What ``mfrsim paper`` computes: :class:`PaperRunConfig` (the full run by default),
:func:`quick_config` (every output, small grids) and the names the sections iterate over.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import control

#: Fisher forms of the Table (control.fisher.FORMS names; the well-posed masking forms).
TABLE_FORMS: tuple[str, ...] = ("exact", "paper", "structured_mu")
COMPARISON_PLANS: tuple[str, ...] = ("lp", "fisher-exact", "fisher-paper", "maxent")


@dataclass(frozen=True)
class PaperRunConfig:
    """What :func:`run_paper` computes (defaults: the full run).

    chis : chi values of Fig. FIMvPert [dB]; n_front : budgets per front.
    log1_gammas : gamma values of eq:ECCMLog1 as printed (the paper: 1e-3 .. 1e-1).
    table_budget, table_chi : the Table's budget (relative) and chi.
    n_starts : SLSQP multistart starts per form (form -> N; forms of TABLE_FORMS, older
        spellings such as "structured-policy" read by control.canonical_form).
    cost_gamma1, cost_gamma2 : Algorithm 1 grid (the paper: 1e-2..1e2 and 1e-3..1e3; gamma2
        here also spans three decades below, where the exact form's scale trades).
    trans_gamma1, trans_gamma2 : Algorithm 2 grid (the paper: 1e-4..1e1 and 1e-5..1e1).
    fisher : Fisher term of Algorithms 1 and 2 ("exact", "paper" or "literal").
    comparison_budget, sample_sizes, n_reps : Fig. Comparison.
    seed : root seed (np.random.SeedSequence) of the multistarts and the trajectories.
    """

    chis: tuple[float, ...] = (5.0, 10.0, 20.0)
    n_front: int = 12
    log1_gammas: tuple[float, ...] = tuple(np.geomspace(1e-3, 1e-1, 9).round(12))
    table_budget: float = 0.2
    table_chi: float = 10.0
    n_starts: tuple[tuple[str, int], ...] = (("exact", 30), ("paper", 200), ("structured_mu", 30))
    cost_gamma1: tuple[float, ...] = (1e-2, 1e-1, 1.0, 1e1, 1e2)
    cost_gamma2: tuple[float, ...] = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3)
    trans_gamma1: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1)
    trans_gamma2: tuple[float, ...] = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1)
    fisher: str = "exact"
    comparison_budget: float = 0.2
    sample_sizes: tuple[int, ...] = (100, 300, 1000, 3000, 10000, 30000, 100000)
    n_reps: int = 100
    seed: int = 2024

    def __post_init__(self) -> None:
        if self.fisher not in ("exact", "paper", "literal"):
            raise ValueError(f"fisher = {self.fisher!r}; expected 'exact', 'paper', 'literal'")
        for name in ("table_budget", "comparison_budget", "table_chi"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"PaperRunConfig: {name} = {v!r} must be > 0")
        if self.n_front < 2 or self.n_reps < 1:
            raise ValueError(f"n_front = {self.n_front} must be >= 2, n_reps = {self.n_reps} >= 1")
        for name in (
            "chis",
            "log1_gammas",
            "cost_gamma1",
            "cost_gamma2",
            "trans_gamma1",
            "trans_gamma2",
            "sample_sizes",
        ):
            vals = getattr(self, name)
            if len(vals) == 0 or any(not (np.isfinite(v) and v > 0) for v in vals):
                raise ValueError(f"PaperRunConfig: {name} = {vals!r} must be positive values")
        starts = []
        for form, n in self.n_starts:
            try:
                name = control.canonical_form(form)
            except ValueError as exc:
                raise ValueError(f"PaperRunConfig: n_starts entry {(form, n)!r}: {exc}") from exc
            if name not in TABLE_FORMS or int(n) < 1:
                raise ValueError(
                    f"PaperRunConfig: n_starts entry {(form, n)!r} is invalid: the form must "
                    f"be one of {TABLE_FORMS} and N >= 1"
                )
            starts.append((name, int(n)))
        object.__setattr__(self, "n_starts", tuple(starts))

    def n_tasks(self) -> int:
        """Units of work (for the progress bar)."""
        return (
            len(self.chis) * (2 * self.n_front + len(self.log1_gammas))
            + 3 * len(TABLE_FORMS)
            + 1
            + len(self.cost_gamma1) * len(self.cost_gamma2)
            + len(self.trans_gamma1) * len(self.trans_gamma2)
            + len(COMPARISON_PLANS) * len(self.sample_sizes)
        )


def quick_config(**overrides) -> PaperRunConfig:
    """A small run with every output (CI; under a minute)."""
    kw = dict(
        chis=(5.0, 10.0, 20.0),
        n_front=4,
        log1_gammas=(1e-3, 1e-2, 1e-1),
        n_starts=(("exact", 2), ("paper", 5), ("structured_mu", 2)),
        cost_gamma1=(1e-2, 1.0),
        cost_gamma2=(1e-3, 1e-1, 1e1),
        trans_gamma1=(1e-3, 1e-1),
        trans_gamma2=(1e-4, 1e-2),
        sample_sizes=(100, 1000, 10000),
        n_reps=5,
    )
    kw.update(overrides)
    return PaperRunConfig(**kw)


#: Progress callback: called with the section's name after each unit of work.
Tick = Callable[[str], None]


def no_tick(_: str) -> None:
    """The default :data:`Tick`: no progress report."""
    return None
