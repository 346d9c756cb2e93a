r"""The paper's parametric MDP (Sec. "Radar-Jammer Interaction", eq:Cost, eq:TransProb).

    c0(i,u)   = (1 - tanh(rho_i,dB / chi)) C_u                                   (eq:Cost)
    P0_ij(u)  = exp(K_i t_u (rho_i - rho_j)_dB) / sum_j' exp(K_i t_u (rho_i - rho_j')_dB)
                                                                                 (eq:TransProb)

with the constants of the paper's Sec. V (10 SINR bins over 0-35 dB, actions Fine Scanning,
Coarse Scanning, Fine Tracking, Coarse Tracking). The paper does not say which SINR
represents a bin; :class:`PaperModelConfig` makes it a setting (``sinr_point``: bin
"centre", the default, or "left" edge).

Facts (DESIGN §5): row i of eq:TransProb is proportional to exp(-K_i t_u rho_j,dB), so it
does not depend on rho_i, and a uniform shift of the bin SINRs cancels: ``sinr_point``
changes c0 only. P0 has entries as small as ~1.5e-11 (K_10 t_4 * 31.5 dB = 24.8 nepers),
so the softmax is evaluated as exp(logit - logsumexp(logits)).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.special import log_softmax

from .mdp import MDP

SINR_POINTS: tuple[str, ...] = ("centre", "left")


@dataclass(frozen=True)
class PaperModelConfig:
    """Constants of the paper's model (Sec. V); defaults are the paper's values.

    n_states : number of uniform SINR bins |X| over [sinr_min_db, sinr_max_db].
    sinr_min_db, sinr_max_db : SINR range [dB].
    sinr_point : representative SINR of a bin, "centre" (default) or "left" edge.
    chi : rate constant of C_rho = 1 - tanh(rho_dB / chi) [dB] (eq:Cost).
    action_labels : names of the |U| actions.
    C_u : (U,) action operation costs (eq:Cost).
    t_u : (U,) action time constants (eq:TransProb).
    K_i : (X,) SINR-dependent transition constants (eq:TransProb).
    """

    n_states: int = 10
    sinr_min_db: float = 0.0
    sinr_max_db: float = 35.0
    sinr_point: str = "centre"
    chi: float = 10.0
    action_labels: tuple[str, ...] = ("fine_scan", "coarse_scan", "fine_track", "coarse_track")
    C_u: tuple[float, ...] = (0.606, 0.407, 0.977, 0.465)
    t_u: tuple[float, ...] = (0.083, 0.413, 0.590, 0.928)
    K_i: tuple[float, ...] = (
        0.0040, 0.0210, 0.0960, 0.1310, 0.2130, 0.5020, 0.5280, 0.7910, 0.8450, 0.8500,
    )  # fmt: skip

    def __post_init__(self) -> None:
        for name in ("action_labels", "C_u", "t_u", "K_i"):
            value = getattr(self, name)
            if isinstance(value, str) or not hasattr(value, "__len__"):
                raise ValueError(f"PaperModelConfig: {name} must be a list, got {value!r}")
            conv = str if name == "action_labels" else float
            object.__setattr__(self, name, tuple(conv(v) for v in value))
        n = self.n_states
        if (
            isinstance(n, bool)
            or not isinstance(n, int | float)
            or not np.isfinite(n)
            or int(n) != n
        ):
            raise ValueError(
                f"PaperModelConfig: n_states must be an integer, got {self.n_states!r}"
            )
        if self.n_states < 2:
            raise ValueError(f"PaperModelConfig: n_states must be >= 2, got {self.n_states!r}")
        for name in ("sinr_min_db", "sinr_max_db", "chi"):
            v = getattr(self, name)
            if not np.isfinite(float(v)):
                raise ValueError(f"PaperModelConfig: {name} must be finite, got {v!r}")
        if not self.sinr_max_db > self.sinr_min_db:
            raise ValueError(
                f"PaperModelConfig: sinr_max_db ({self.sinr_max_db!r}) must exceed "
                f"sinr_min_db ({self.sinr_min_db!r})"
            )
        if not self.chi > 0:
            raise ValueError(f"PaperModelConfig: chi must be > 0 dB, got {self.chi!r}")
        if self.sinr_point not in SINR_POINTS:
            raise ValueError(
                f"PaperModelConfig: sinr_point must be one of {SINR_POINTS}, "
                f"got {self.sinr_point!r}"
            )
        n_actions = len(self.action_labels)
        if n_actions < 1:
            raise ValueError("PaperModelConfig: action_labels must not be empty")
        for name, n in (("C_u", n_actions), ("t_u", n_actions), ("K_i", self.n_states)):
            value = getattr(self, name)
            if len(value) != n:
                raise ValueError(
                    f"PaperModelConfig: {name} has {len(value)} entries, expected {n} "
                    f"({'|U| = len(action_labels)' if name != 'K_i' else '|X| = n_states'})"
                )
            bad = [k for k, v in enumerate(value) if not (np.isfinite(v) and v >= 0)]
            if bad:
                raise ValueError(
                    f"PaperModelConfig: {name}[{bad[0]}] = {value[bad[0]]!r} must be finite "
                    "and >= 0"
                )

    @property
    def n_actions(self) -> int:
        """|U|."""
        return len(self.action_labels)

    def bin_edges_db(self) -> np.ndarray:
        """(X + 1,) uniform bin edges [dB]."""
        return np.linspace(self.sinr_min_db, self.sinr_max_db, self.n_states + 1)

    def bin_sinr_db(self) -> np.ndarray:
        """(X,) representative SINR rho_i,dB of each bin [dB] (``sinr_point``)."""
        edges = self.bin_edges_db()
        if self.sinr_point == "left":
            return edges[:-1].copy()
        return 0.5 * (edges[:-1] + edges[1:])

    def state_labels(self) -> tuple[str, ...]:
        """Bin ranges, e.g. "0-3.5 dB"."""
        e = self.bin_edges_db()
        return tuple(f"{lo:g}-{hi:g} dB" for lo, hi in zip(e[:-1], e[1:], strict=True))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the settings (the keys of a scenario's ``[control.paper]`` table)."""
        return tuple(f.name for f in fields(cls))


def paper_cost(config: PaperModelConfig) -> np.ndarray:
    """c0 (X, U) of eq:Cost: (1 - tanh(rho_i,dB / chi)) C_u, for a :class:`PaperModelConfig`
    ``config`` (rho_i from its ``sinr_point``)."""
    c_rho = 1.0 - np.tanh(config.bin_sinr_db() / config.chi)
    return c_rho[:, None] * np.asarray(config.C_u)[None, :]


def paper_transitions(config: PaperModelConfig) -> np.ndarray:
    """P0 (U, X, X) of eq:TransProb for a :class:`PaperModelConfig` ``config``, evaluated as a
    log-softmax over j (no overflow/underflow to 0 for the paper's constants: the smallest
    entry is ~1.5e-11)."""
    rho = config.bin_sinr_db()
    K = np.asarray(config.K_i)
    t = np.asarray(config.t_u)
    logits = t[:, None, None] * K[None, :, None] * (rho[None, :, None] - rho[None, None, :])
    return np.exp(log_softmax(logits, axis=2))


def paper_model(
    config: PaperModelConfig | None = None,
    *,
    chi: float | None = None,
    sinr_point: str | None = None,
) -> MDP:
    """The paper's MDP (eq:Cost, eq:TransProb) for ``config`` (default: the paper's values).

    chi, sinr_point : override the config's settings of the same name.
    Returns an :class:`~control.mdp.MDP` with state labels (bin ranges) and action labels.
    """
    config = PaperModelConfig() if config is None else config
    overrides = {k: v for k, v in (("chi", chi), ("sinr_point", sinr_point)) if v is not None}
    if overrides:
        config = replace(config, **overrides)
    return MDP(
        paper_transitions(config),
        paper_cost(config),
        state_labels=config.state_labels(),
        action_labels=config.action_labels,
    )
