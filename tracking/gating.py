r"""Gating: which track-measurement pairs the associator may assign (step 3 of
:meth:`tracking.Tracker.step`).

A pair passes when it is inside a conservative Cartesian pre-gate (k-d tree,
:func:`tracking.association.pregate`) and then gets its chi^2 distance d^2 = y' S^-1 y from
the measurement model's innovations, with range-rate where it is measured and the model
gates on it (gate dimension 3, else 2). Tracks are predicted to each measurement's own
time. The chi^2 thresholds themselves are the associator's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .association import GNNAssociator, pregate
from .filters import MeasurementArrays, MeasurementModel, mahalanobis_sq
from .models import MotionModel

#: Tracks predicted to a time: t -> (X (n, dx), P (n, dx, dx)).
Predictor = Callable[[float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Gated:
    """Track-measurement pairs inside the gate: indices (p,), d^2 = y' S^-1 y (p,), and the
    gate dimension (p,), 3 with range-rate, else 2."""

    track: np.ndarray
    meas: np.ndarray
    d2: np.ndarray
    dim: np.ndarray

    @staticmethod
    def concat(parts: list[Gated]) -> Gated:
        if not parts:
            return Gated(
                np.zeros(0, dtype=np.intp),
                np.zeros(0, dtype=np.intp),
                np.zeros(0),
                np.zeros(0, dtype=int),
            )
        return Gated(
            *(
                np.concatenate([getattr(g, f) for g in parts])
                for f in ("track", "meas", "d2", "dim")
            )
        )


def gate(
    ma: MeasurementArrays | None,
    t: float,
    x_t: np.ndarray,
    P_t: np.ndarray,
    predict: Predictor,
    motion: MotionModel,
    model: MeasurementModel,
    associator: GNNAssociator,
) -> Gated:
    """Gate: chi^2 distances of the pairs that pass the Cartesian pre-gate, per
    measurement time. (x_t, P_t) are the tracks already predicted to the step time t;
    ``predict`` predicts them to any other measurement time."""
    if not len(x_t) or ma is None:
        return Gated.concat([])
    pidx = list(motion.position_index)
    zc, Rc = ma.cartesian()
    lam_R = np.linalg.eigvalsh(Rc)[:, -1]
    gmax = associator.threshold(3)
    parts = []
    for tau in np.unique(ma.time_s):
        J = np.flatnonzero(ma.time_s == tau)
        xp, Pp = (x_t, P_t) if tau == t else predict(float(tau))
        ii, jj = pregate(xp[:, pidx], Pp[:, pidx][:, :, pidx], zc[J], lam_R[J].max(), gmax)
        if len(ii):
            parts += gate_distances(xp, Pp, ma, ii, J[jj], motion, model)
    return Gated.concat(parts)


def gate_distances(
    xp, Pp, ma: MeasurementArrays, ii, jj, motion: MotionModel, model: MeasurementModel
) -> list[Gated]:
    """d^2 of candidate pairs (xp[ii], ma[jj]), with range-rate where measured and gated."""
    rr = ma.has_rr[jj] & model.gates_range_rate
    out = []
    for with_rr in (False, True):
        sel = rr == with_rr
        if np.any(sel):
            a, b = ii[sel], jj[sel]
            y, S = model.innovations(
                xp[a],
                Pp[a],
                ma,
                b,
                motion.position_index,
                motion.velocity_index,
                with_rr=with_rr,
            )
            out.append(Gated(a, b, mahalanobis_sq(y, S), np.full(len(a), 3 if with_rr else 2)))
    return out


def speed_gate(
    gated: Gated,
    single: np.ndarray,
    X0: np.ndarray,
    P0: np.ndarray,
    t0: np.ndarray,
    ma: MeasurementArrays,
    motion: MotionModel,
    max_speed_mps: float,
    gamma: float,
) -> Gated:
    """Drop the pairs of single-hit tracks (``single`` (n,) bool: velocity known only from
    the prior) whose measurement is farther than a target of speed ``max_speed_mps`` can
    reach: ||z_c - p0|| > v_max (tau - t0) + sqrt(gamma (lambda_max(P0_pos) +
    lambda_max(R_c))), with p0, P0 the track's initiating position and covariance at t0,
    z_c, R_c the converted measurement at tau and gamma the 2-D chi^2 gate threshold (so
    the position errors of both ends are allowed at the gate probability). The classical
    velocity gate of two-point initiation (Blackman & Popoli 1999, Sec. 3.4)."""
    if not (np.isfinite(max_speed_mps) and len(gated.track)):
        return gated
    sel = single[gated.track]
    if not sel.any():
        return gated
    i, j = gated.track[sel], gated.meas[sel]
    pidx = list(motion.position_index)
    zc, Rc = ma.cartesian()
    d = np.linalg.norm(zc[j] - X0[i][:, pidx], axis=1)
    lam_P = np.linalg.eigvalsh(P0[i][:, pidx][:, :, pidx])[:, -1]
    lam_R = np.linalg.eigvalsh(Rc[j])[:, -1]
    reach = max_speed_mps * (ma.time_s[j] - t0[i]) + np.sqrt(gamma * (lam_P + lam_R))
    keep = ~sel
    keep[sel] = d <= reach
    return Gated(gated.track[keep], gated.meas[keep], gated.d2[keep], gated.dim[keep])


def inside_confirmed_gates(
    gated: Gated, confirmed: np.ndarray, associator: GNNAssociator
) -> set[int]:
    """Measurements inside the gate of a confirmed track; ``confirmed`` (n,) bool per
    track."""
    if not len(gated.track):
        return set()
    conf = confirmed[gated.track]
    thr = np.where(gated.dim == 3, associator.threshold(3), associator.threshold(2))
    return set(gated.meas[conf & (gated.d2 < thr)].tolist())
