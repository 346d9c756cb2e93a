r"""Radar-observable candidate features of the state (:mod:`control.state_design`).

Each is computed from what the radar itself knows after epoch k — its tracks, its dwells,
its own mode and navigation — and labels the state x_{k+1} (the state x_{k+1} is the bin of
epoch k's SINR, so its features come from the same epoch):

* ``n_confirmed``: confirmed tracks, in classes of their count;
* ``track_range``: mean range of the confirmed tracks from the platform (terciles of the
  exploration; "no track" its own level);
* ``closing``: whether the confirmed tracks close on the platform on average (range rate
  from the tracks' velocities and the platform's own, from its navigation);
* ``interference``: mean SINR loss of the epoch's dwells to their interference-free SNR
  (snr_db - sinr_opt_db over the illuminated targets), the model of the noise-floor rise
  the radar sees in its training data (jammers, clutter), in terciles;
* ``previous_bin``: the SINR bin of x_k (a second-order memory);
* ``previous_mode``: the mode class of u_k (the action label before its first "_", e.g.
  fine / coarse).

Continuous values are cut at the terciles of the exploration (:class:`FeatureCuts`, fitted
once and then applied unchanged to the closed loop and to replay).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import control
from sim.engine import EpochRecord
from sim.scenario.model import STATE_FEATURES

#: the candidate features, in the order they are offered to the selection (the choices of
#: the scenario key control.state.features)
CANDIDATES = STATE_FEATURES


def raw_features(records: Sequence[EpochRecord]) -> dict[str, np.ndarray]:
    """(n,) raw value of each feature per record (NaN where undefined: no confirmed track,
    no illuminated target)."""
    n = len(records)
    pos = np.array([r.result.platform_position_m[:2] for r in records], dtype=float)
    t = np.array([r.t_s for r in records], dtype=float)
    vel = np.zeros((n, 2))
    if n > 1:  # backward differences: the value at k needs only epochs k - 1 and k (online)
        d = np.diff(pos, axis=0) / np.maximum(np.diff(t), 1e-9)[:, None]
        vel[1:], vel[0] = d, d[0]
    out = {k: np.full(n, np.nan) for k in ("n_confirmed", "track_range", "closing", "interference")}
    for k, r in enumerate(records):
        conf = [tr for tr in r.result.tracks if tr.status == "confirmed"]
        out["n_confirmed"][k] = len(conf)
        if conf:
            p = np.array([tr.x[list(tr.position_index)] for tr in conf]) - pos[k]
            v = np.array([tr.x[list(tr.velocity_index)] for tr in conf]) - vel[k]
            rng_m = np.hypot(p[:, 0], p[:, 1])
            out["track_range"][k] = rng_m.mean()
            out["closing"][k] = float(np.mean(np.sum(p * v, axis=1) / np.maximum(rng_m, 1.0)))
        loss = [
            s - o
            for dw in r.result.dwells
            for s, o in zip(dw.snr_db, dw.sinr_opt_db, strict=True)
            if np.isfinite(s) and np.isfinite(o)
        ]
        if loss:
            out["interference"][k] = float(np.mean(loss))
    out["previous_bin"] = np.array([r.state_bin for r in records], dtype=float)
    out["previous_mode"] = np.array([r.action for r in records], dtype=float)
    return out


def raw_of(
    records: Sequence[EpochRecord], prev: Sequence[EpochRecord] = ()
) -> dict[str, np.ndarray]:
    """(n+1,) raw features of x_0..x_n for ``records`` (x_{k+1} from record k); x_0 from
    ``prev[-1]`` (the epochs before the first record; two give x_0 the same platform velocity
    the online state had), or undefined (NaN; bin and mode 0) when ``prev`` is empty."""
    prev = list(prev)[-2:]
    if prev:
        return {k: v[len(prev) - 1 :] for k, v in raw_features([*prev, *records]).items()}
    out = {}
    for k, v in raw_features(records).items():
        first = 0.0 if k in ("previous_bin", "previous_mode") else np.nan
        out[k] = np.concatenate([[first], v])
    out["previous_bin"] = np.maximum(out["previous_bin"], 0.0)
    return out


@dataclass(frozen=True)
class FeatureCuts:
    """How raw values become levels: ``edges`` per continuous feature (values below
    edges[0] -> 0, ...; NaN -> the last level), the count classes of ``n_confirmed``, and
    the mode class of every action."""

    edges: dict[str, tuple[float, ...]]
    count_edges: tuple[float, ...]
    mode_class: tuple[int, ...]
    bin_map: tuple[int, ...]

    @classmethod
    def fit(cls, raw: dict[str, np.ndarray], action_labels: Sequence[str], bin_map: Sequence[int]):
        """Terciles of the exploration's values (duplicates dropped); ``bin_map`` maps the
        SINR grid's bins to the reachable states (:attr:`control.EmpiricalMDP.bin_map`)."""
        edges = {}
        for name in ("track_range", "interference"):
            v = raw[name][np.isfinite(raw[name])]
            edges[name] = tuple(np.unique(np.quantile(v, [1 / 3, 2 / 3]))) if v.size else ()
        c = raw["n_confirmed"]
        count_edges = tuple(np.unique(np.quantile(c, [1 / 3, 2 / 3]))) if c.size else ()
        classes = sorted({lab.split("_")[0] for lab in action_labels})
        mode_class = tuple(classes.index(lab.split("_")[0]) for lab in action_labels)
        return cls(edges, count_edges, mode_class, tuple(int(b) for b in bin_map))

    def levels(self, raw: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, int]]:
        """(labels (n,), n_levels) of every candidate."""

        def cut(v, e):
            lab = np.searchsorted(np.asarray(e), v, side="right")
            return np.where(np.isfinite(v), lab, len(e) + 1), len(e) + 2

        out = {
            "track_range": cut(raw["track_range"], self.edges["track_range"]),
            "interference": cut(raw["interference"], self.edges["interference"]),
            "n_confirmed": cut(raw["n_confirmed"], self.count_edges),
            "closing": (
                np.where(np.isfinite(raw["closing"]), (raw["closing"] < 0).astype(int), 2),
                3,
            ),
            "previous_bin": (
                np.asarray(self.bin_map)[raw["previous_bin"].astype(int)],
                max(self.bin_map) + 1,
            ),
            "previous_mode": (
                np.asarray(self.mode_class)[raw["previous_mode"].astype(int)],
                max(self.mode_class) + 1,
            ),
        }
        return {k: (np.asarray(v, dtype=int), int(n)) for k, (v, n) in out.items()}

    def to_dict(self) -> dict:
        return {
            "edges": {k: list(v) for k, v in self.edges.items()},
            "count_edges": list(self.count_edges),
            "mode_class": list(self.mode_class),
            "bin_map": list(self.bin_map),
        }


def candidate_features(
    records: Sequence[EpochRecord], cuts: FeatureCuts, first: dict[str, int] | None = None
) -> list[control.Feature]:
    """The candidates aligned with the states x_0..x_n of ``records`` (n records): x_{k+1}
    takes the features of record k; x_0 those of ``first`` (the warm-up's last epoch, or
    level 0 of each)."""
    lv = cuts.levels(raw_features(records))
    feats = []
    for name in CANDIDATES:
        lab, n = lv[name]
        x0 = 0 if first is None else int(first[name])
        feats.append(control.Feature(name, np.concatenate([[x0], lab]), n))
    return feats
