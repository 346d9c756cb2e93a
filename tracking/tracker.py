r"""Multi-target tracker: gating, GNN association, Kalman updates, M-of-N, deletion.

One verb, :meth:`Tracker.step` (measurements of one dwell / scan / epoch, time t). Parts
are passed to the constructor (Stone Soup style): the motion model, the measurement model
(EKF in polar or converted-measurement KF), the associator, the initiator, the
track-management rules and the classifier.

Per step:
1. validate everything (t > previous t, each measurement time in (t_prev, t], finite
   numbers, covariances); nothing is changed if anything is wrong;
2. predict each track from its *last update* to each measurement time (one interval;
   the discrete-white-noise model is not time-consistent, so coasts are never chained);
3. gate (chi^2 on the innovation, with a conservative k-d-tree pre-gate in Cartesian
   space) and assign by GNN (:mod:`tracking.association`);
4. update assigned tracks with filterpy, count a miss for every unassigned track the dwell
   looked at (``visited``), coast the others;
5. confirm tentative tracks with M hits in their first N opportunities, delete tentative
   tracks that can no longer make it, confirmed tracks after ``max_misses`` consecutive
   misses, and any track whose predicted position std exceeds ``max_position_std_m``;
6. start a tentative track on each unassigned measurement (optionally only those outside
   every confirmed track's gate); track ids are 1, 2, 3, ... in order of creation, and
   within a step in measurement order, so runs are reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.spatial import cKDTree

from .association import GNNAssociator
from .classify import BayesClassifier
from .filters import (
    ConvertedKF,
    MeasurementArrays,
    MeasurementModel,
    PolarEKF,
    innovations,
    mahalanobis_sq,
    update_batch,
    uses_rr_in_gate,
)
from .measurement import Measurement
from .models import ConstantVelocity, MotionModel

Status = Literal["tentative", "confirmed"]

#: Safety factor on the Cartesian pre-gate radius (covers linearisation differences).
PREGATE_FACTOR = 1.5


@dataclass(frozen=True)
class MeasurementInitiator:
    """Start a track from one measurement.

    Position and its covariance: the unbiased converted measurement. Velocity: the radial
    component (relative to the ground) from range-rate when measured, with variance
    sigma_rdot^2; the unknown components have mean 0 and std ``speed_std_mps``.
    exclude_gated_by_confirmed : do not start tracks on measurements inside the gate of a
        confirmed track (they are most likely split or extra detections of that target).
    """

    speed_std_mps: float = 300.0
    exclude_gated_by_confirmed: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_std_mps) and self.speed_std_mps > 0):
            raise ValueError(f"speed_std_mps must be finite and > 0, got {self.speed_std_mps!r}")

    def initiate(self, meas: Measurement, motion: MotionModel) -> tuple[np.ndarray, np.ndarray]:
        """State (dx,) and covariance (dx, dx) of a track started on one measurement."""
        X, P = self.initiate_batch(MeasurementArrays.from_measurements([meas]), motion)
        return X[0], P[0]

    def initiate_batch(
        self, ma: MeasurementArrays, motion: MotionModel
    ) -> tuple[np.ndarray, np.ndarray]:
        """States (k, dx) and covariances (k, dx, dx) for k stacked measurements."""
        k = len(ma.time_s)
        zc, Rc = ma.cartesian()
        az = ma.z[:, 1]
        u = np.stack([np.cos(az), np.sin(az)], -1)
        w = np.stack([-u[:, 1], u[:, 0]], -1)
        s2 = self.speed_std_mps**2
        has = ma.has_rr
        # radial ground velocity = rdot + u . v_sensor (measured), cross-range unknown
        vr = np.where(has, ma.z[:, 2] + np.einsum("ki,ki->k", u, ma.sensor_vel), 0.0)
        vel = vr[:, None] * u
        uu, ww = u[:, :, None] * u[:, None, :], w[:, :, None] * w[:, None, :]
        Pv = np.where(has[:, None, None], ma.R[:, 2, 2][:, None, None] * uu + s2 * ww,
                      s2 * np.eye(2)[None])
        dx = motion.dim_x
        pi, vi = list(motion.position_index), list(motion.velocity_index)
        X = np.zeros((k, dx))
        X[:, pi] = zc
        X[:, vi] = vel
        P = np.zeros((k, dx, dx))
        P[:, pi[0], pi[0]], P[:, pi[0], pi[1]] = Rc[:, 0, 0], Rc[:, 0, 1]
        P[:, pi[1], pi[0]], P[:, pi[1], pi[1]] = Rc[:, 1, 0], Rc[:, 1, 1]
        P[:, vi[0], vi[0]], P[:, vi[0], vi[1]] = Pv[:, 0, 0], Pv[:, 0, 1]
        P[:, vi[1], vi[0]], P[:, vi[1], vi[1]] = Pv[:, 1, 0], Pv[:, 1, 1]
        if dx == 6:  # nearly-constant acceleration: prior on the acceleration
            P[:, 2, 2] = P[:, 5, 5] = motion.accel_std_mps2**2
        return X, P


@dataclass(frozen=True)
class TrackManagement:
    """M-of-N confirmation and deletion rules.

    confirm_m, confirm_n : a tentative track is confirmed with confirm_m hits in its first
        confirm_n opportunities (its initiating detection counts as hit and opportunity 1),
        and deleted as soon as that can no longer happen; 1 <= confirm_m <= confirm_n.
    max_misses : a confirmed track is deleted after this many consecutive misses (>= 1).
    max_position_std_m : delete a track not updated in a step whose predicted position
        std (sqrt of the largest eigenvalue of its position covariance at t) exceeds this
        [m]; inf (default) disables the rule.
    """

    confirm_m: int = 2
    confirm_n: int = 3
    max_misses: int = 3
    max_position_std_m: float = math.inf

    def __post_init__(self) -> None:
        m, n = self.confirm_m, self.confirm_n
        if int(m) != m or int(n) != n or not (1 <= m <= n):
            raise ValueError(f"need integers 1 <= confirm_m <= confirm_n, got {m!r}, {n!r}")
        if int(self.max_misses) != self.max_misses or self.max_misses < 1:
            raise ValueError(f"max_misses must be an integer >= 1, got {self.max_misses!r}")
        if not self.max_position_std_m > 0:
            raise ValueError(f"max_position_std_m must be > 0, got {self.max_position_std_m!r}")


@dataclass(frozen=True)
class Track:
    """A track at the time of the step that returned it.

    track_id : 1, 2, 3, ... in order of creation
    time_s : the step time t [s]
    x (dx,), P (dx, dx) : state and covariance predicted to ``time_s`` (equal to the
        posterior when the track was updated at time_s); ordering as the motion model.
    position_index, velocity_index : indices of (x, y) and (vx, vy) in x
    last_update_s : time of the measurement that last updated the track [s]
    hits, opportunities : detections associated, and dwells that looked at the track
        (hits plus misses; coasting while not visited is no opportunity)
    consecutive_misses : misses since the last hit
    status : "tentative" or "confirmed"
    class_names : names of the classifier's classes (empty without a classifier)
    class_posterior : (C,) over ``class_names`` (None without a classifier)
    innovation, innovation_cov : y (m,) and S (m, m) of this step's update (None when the
        track was not updated in this step); nis = y' S^-1 y.
    """

    track_id: int
    status: Status
    time_s: float
    x: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    position_index: tuple[int, int]
    velocity_index: tuple[int, int]
    last_update_s: float
    hits: int
    opportunities: int
    consecutive_misses: int
    class_names: tuple[str, ...] = ()
    class_posterior: np.ndarray | None = field(default=None, repr=False)
    innovation: np.ndarray | None = field(default=None, repr=False)
    innovation_cov: np.ndarray | None = field(default=None, repr=False)
    nis: float | None = None

    @property
    def updated(self) -> bool:
        return self.innovation is not None

    @property
    def position_m(self) -> np.ndarray:
        return self.x[list(self.position_index)]

    @property
    def velocity_mps(self) -> np.ndarray:
        return self.x[list(self.velocity_index)]

    @property
    def position_cov(self) -> np.ndarray:
        return self.P[np.ix_(self.position_index, self.position_index)]

    @property
    def most_likely_class(self) -> str | None:
        if self.class_posterior is None:
            return None
        return self.class_names[int(np.argmax(self.class_posterior))]


@dataclass
class _Record:
    track_id: int
    x: np.ndarray
    P: np.ndarray
    last_update_s: float
    status: Status
    hits: int
    opportunities: int
    consecutive_misses: int
    rcs_ll: np.ndarray
    y: np.ndarray | None = None
    S: np.ndarray | None = None
    nis: float | None = None


Visited = None | Iterable[int] | Callable[[np.ndarray], np.ndarray]


def _check_arrays(ma: MeasurementArrays, meas: list[Measurement]) -> None:
    """Re-check stacked measurements (a frozen dataclass can still be forced)."""
    ok = np.isfinite(ma.z).all(1) & np.isfinite(ma.R).all((1, 2))
    ok &= np.isfinite(ma.sensor_pos).all(1) & np.isfinite(ma.sensor_vel).all(1) & (ma.z[:, 0] > 0)
    if not ok.all():
        bad = int(np.flatnonzero(~ok)[0])
        raise ValueError(f"measurement {bad} has a non-finite or invalid value: {meas[bad]!r}")
    sym = np.abs(ma.R - np.swapaxes(ma.R, 1, 2)).max((1, 2)) <= 1e-9 * np.abs(ma.R).max((1, 2))
    pd = np.linalg.eigvalsh(0.5 * (ma.R + np.swapaxes(ma.R, 1, 2)))[:, 0] > 0
    if not (sym & pd).all():
        bad = int(np.flatnonzero(~(sym & pd))[0])
        raise ValueError(
            f"measurement {bad} covariance must be symmetric positive definite, got "
            f"{meas[bad].R!r}"
        )
    # the gate and the initiator use the unbiased converted position: a finite polar
    # measurement can still convert to inf/nan (sigma_az >~ 38 rad underflows
    # exp(-sigma_az^2 / 2); a range near the float limit overflows)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        zc, Rc = ma.cartesian()
    okc = np.isfinite(zc).all(1) & np.isfinite(Rc).all((1, 2))
    if not okc.all():
        bad = int(np.flatnonzero(~okc)[0])
        raise ValueError(
            f"measurement {bad} converts to a non-finite Cartesian position {zc[bad]!r} "
            f"(range_m={meas[bad].range_m!r}, sigma_azimuth_rad="
            f"{meas[bad].sigma_azimuth_rad!r}): {meas[bad]!r}"
        )


class Tracker:
    """Multi-target GNN tracker (see the module docstring for what one step does).

    Parts (keyword-only; each defaults to the part's own defaults):
    motion : ConstantVelocity (default) or NearlyConstantAcceleration
    measurement_model : PolarEKF (default; range-rate in the update) or ConvertedKF
    associator : GNNAssociator (chi^2 gate probability, default 0.999)
    initiator : MeasurementInitiator (how a track starts from one measurement)
    management : TrackManagement (M-of-N confirmation, deletion rules)
    classifier : BayesClassifier, or None (default) for no class posterior
    """

    def __init__(
        self,
        *,
        motion: MotionModel | None = None,
        measurement_model: MeasurementModel | None = None,
        associator: GNNAssociator | None = None,
        initiator: MeasurementInitiator | None = None,
        management: TrackManagement | None = None,
        classifier: BayesClassifier | None = None,
    ) -> None:
        self.motion = motion if motion is not None else ConstantVelocity()
        self.measurement_model = measurement_model if measurement_model is not None else PolarEKF()
        self.associator = associator if associator is not None else GNNAssociator()
        self.initiator = initiator if initiator is not None else MeasurementInitiator()
        self.management = management if management is not None else TrackManagement()
        self.classifier = classifier
        if not isinstance(self.measurement_model, PolarEKF | ConvertedKF):
            raise TypeError(
                f"measurement_model must be PolarEKF or ConvertedKF, got {self.measurement_model!r}"
            )
        self.time_s: float | None = None
        self.deleted_ids: tuple[int, ...] = ()
        self._records: dict[int, _Record] = {}
        self._next_id = 1

    # ------------------------------------------------------------------ public

    @property
    def tracks(self) -> tuple[Track, ...]:
        """The live tracks at the last step's time (empty before the first step)."""
        if self.time_s is None:
            return ()
        recs = list(self._records.values())
        X, P = self._predict_all(recs, self.time_s)
        return tuple(self._snapshot(r, x, p) for r, x, p in zip(recs, X, P, strict=True))

    def step(
        self, measurements: Sequence[Measurement], t: float, *, visited: Visited = None
    ) -> tuple[Track, ...]:
        """Process the measurements of one dwell/scan and return the live tracks at t.

        measurements : Measurement objects with time_s in (previous t, t]
        t : time of this step (s), strictly after the previous step's
        visited : which existing tracks this step's dwells looked at (an unassigned visited
            track scores a miss; others coast). None = all; an iterable of track ids; or a
            callable mapping predicted positions (n, 2) at t to a bool mask (n,).
        """
        meas, t = self._validate(measurements, t)
        recs = list(self._records.values())
        model, motion = self.measurement_model, self.motion
        pidx, vidx = motion.position_index, motion.velocity_index
        n, M = len(recs), len(meas)
        ma = MeasurementArrays.from_measurements(meas) if M else None
        if ma is not None:
            _check_arrays(ma, meas)
        # predicted positions at t, for `visited` and deletion by covariance growth
        x_t, P_t = self._predict_all(recs, t)
        visited_mask = self._resolve_visited(visited, recs, x_t)

        # ---- gating ------------------------------------------------------------------
        pi_, pj, pd2, pdim = [], [], [], []
        if n and M:
            zc, Rc = ma.cartesian()
            lam_R = np.linalg.eigvalsh(Rc)[:, -1]
            gmax = self.associator.threshold(3)
            for tau in np.unique(ma.time_s):
                J = np.flatnonzero(ma.time_s == tau)
                xp, Pp = self._predict_all(recs, float(tau))
                lam_P = np.linalg.eigvalsh(Pp[:, list(pidx)][:, :, list(pidx)])[:, -1]
                radius = PREGATE_FACTOR * np.sqrt(gmax * (lam_P + lam_R[J].max()))
                tree = cKDTree(zc[J])
                hits = tree.query_ball_point(xp[:, list(pidx)], r=radius)
                ii = np.repeat(np.arange(n), [len(h) for h in hits])
                if len(ii) == 0:
                    continue
                jj = J[np.concatenate([np.asarray(h, dtype=np.intp) for h in hits])]
                rr = ma.has_rr[jj] & uses_rr_in_gate(model)
                for with_rr in (False, True):
                    sel = rr == with_rr
                    if not np.any(sel):
                        continue
                    a, b = ii[sel], jj[sel]
                    y, S = innovations(model, xp[a], Pp[a], ma, b, pidx, vidx, with_rr=with_rr)
                    pi_.append(a)
                    pj.append(b)
                    pd2.append(mahalanobis_sq(y, S))
                    pdim.append(np.full(len(a), 3 if with_rr else 2))
        if pi_:
            pi_a, pj_a = np.concatenate(pi_), np.concatenate(pj)
            pd2_a, pdim_a = np.concatenate(pd2), np.concatenate(pdim)
        else:
            pi_a = pj_a = np.zeros(0, dtype=np.intp)
            pd2_a, pdim_a = np.zeros(0), np.zeros(0, dtype=int)
        pairs = self.associator.assign(n, M, pi_a, pj_a, pd2_a, pdim_a)

        # ---- updates (computed on copies; committed at the end) ----------------------
        mg = self.management
        new: dict[int, _Record] = {}
        assigned_meas = {j for _, j in pairs}
        assigned = dict(pairs)
        if pairs:
            dts = np.array([meas[j].time_s - recs[i].last_update_s for i, j in pairs])
            ia = np.array([i for i, _ in pairs])
            ja = np.array([j for _, j in pairs])
            F, Q = motion.F_batch(dts), motion.Q_batch(dts)
            X0 = np.array([recs[i].x for i in ia])
            P0 = np.array([recs[i].P for i in ia])
            xp = np.einsum("nij,nj->ni", F, X0)                     # x = F x
            Pp = F @ P0 @ np.swapaxes(F, 1, 2) + Q                   # P = F P F' + Q
            res = update_batch(model, xp, Pp, ma, ja, pidx, vidx)
            upd = dict(zip(ia.tolist(), res, strict=True))
            Ps = np.array([u[1] for u in upd.values()])
            if not np.all(np.isfinite(Ps)) or np.linalg.eigvalsh(Ps)[:, 0].min() < -1e-9 * (
                np.abs(Ps).max()
            ):
                bad = [recs[i].track_id for i, u in upd.items()
                       if not np.all(np.isfinite(u[1])) or np.linalg.eigvalsh(u[1])[0] < 0]
                raise ValueError(f"update left a non-PSD covariance on tracks {bad}")
        for k, rec in enumerate(recs):
            r = _Record(**{**rec.__dict__, "y": None, "S": None, "nis": None})
            if k in assigned:
                m = meas[assigned[k]]
                x, P, y, S = upd[k]
                r.x, r.P, r.last_update_s = x, P, m.time_s
                r.y, r.S = np.asarray(y, float).ravel(), np.asarray(S, float)
                r.nis = float(mahalanobis_sq(r.y[None], r.S[None])[0])
                r.hits += 1
                r.opportunities += 1
                r.consecutive_misses = 0
                if self.classifier is not None and m.rcs_m2 is not None:
                    r.rcs_ll = r.rcs_ll + self.classifier.rcs_log_likelihood(m.rcs_m2)
            elif visited_mask[k]:
                r.opportunities += 1
                r.consecutive_misses += 1
            within_n = r.opportunities <= mg.confirm_n
            if r.status == "tentative" and within_n and r.hits >= mg.confirm_m:
                r.status = "confirmed"
            new[r.track_id] = r
        deleted = []
        for k, r in enumerate(list(new.values())):
            if r.status == "tentative":
                dead = r.hits + max(mg.confirm_n - r.opportunities, 0) < mg.confirm_m
            else:
                dead = r.consecutive_misses >= mg.max_misses
            if not dead and math.isfinite(mg.max_position_std_m) and k not in assigned:
                Ppos = P_t[k][np.ix_(pidx, pidx)]
                dead = float(np.linalg.eigvalsh(Ppos)[-1]) > mg.max_position_std_m**2
            if dead:
                deleted.append(r.track_id)
                del new[r.track_id]

        # ---- initiation --------------------------------------------------------------
        blocked: set[int] = set()
        if self.initiator.exclude_gated_by_confirmed and len(pi_a):
            conf = np.array([recs[i].status == "confirmed" for i in pi_a])
            thr = np.where(pdim_a == 3, self.associator.threshold(3), self.associator.threshold(2))
            blocked = set(pj_a[conf & (pd2_a < thr)].tolist())
        next_id = self._next_id
        n_classes = len(self.classifier.classes) if self.classifier is not None else 0
        start = [j for j in range(M) if j not in assigned_meas and j not in blocked]
        if start:
            sub = MeasurementArrays(*(getattr(ma, f)[start] for f in (
                "z", "R", "has_rr", "sensor_pos", "sensor_vel", "time_s")))
            X0, P0 = self.initiator.initiate_batch(sub, motion)
            pd = np.linalg.eigvalsh(P0)[:, 0] > 0
            if not pd.all():
                bad = start[int(np.flatnonzero(~pd)[0])]
                raise ValueError(f"initial covariance from measurement {bad} is not positive "
                                 f"definite: {P0[int(np.flatnonzero(~pd)[0])]!r}")
        status: Status = "confirmed" if mg.confirm_m == 1 else "tentative"
        for q, j in enumerate(start):
            m = meas[j]
            rcs_ll = np.zeros(n_classes)
            if self.classifier is not None and m.rcs_m2 is not None:
                rcs_ll = self.classifier.rcs_log_likelihood(m.rcs_m2)
            new[next_id] = _Record(next_id, X0[q], P0[q], m.time_s, status, 1, 1, 0, rcs_ll)
            next_id += 1

        # ---- commit ------------------------------------------------------------------
        self._records = new
        self._next_id = next_id
        self.time_s = t
        self.deleted_ids = tuple(deleted)
        return self.tracks

    # ------------------------------------------------------------------ helpers

    def _validate(self, measurements, t) -> tuple[list[Measurement], float]:
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"t must be a number, got {t!r}") from None
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if self.time_s is not None and t <= self.time_s:
            raise ValueError(
                f"dt must be > 0: step time t={t!r} is not after the previous step {self.time_s!r}"
            )
        meas = list(measurements)
        for k, m in enumerate(meas):
            if not isinstance(m, Measurement):
                raise TypeError(
                    f"measurement {k} must be a tracking.Measurement, got {type(m).__name__}"
                )
            if m.time_s > t or (self.time_s is not None and m.time_s <= self.time_s):
                raise ValueError(
                    f"measurement {k} has time_s={m.time_s!r} outside (previous step "
                    f"{self.time_s!r}, t={t!r}]"
                )
            if isinstance(self.measurement_model, ConvertedKF) and m.covariance is not None:
                if m.covariance[0, 1] != 0.0:
                    raise ValueError(
                        f"measurement {k}: ConvertedKF needs uncorrelated range and azimuth "
                        f"errors, got covariance[0, 1] = {m.covariance[0, 1]!r}"
                    )
        return meas, t

    def _predict_all(self, recs: list[_Record], t: float) -> tuple[np.ndarray, np.ndarray]:
        """All tracks predicted from their last update to t: (n, dx), (n, dx, dx)."""
        dx = self.motion.dim_x
        if not recs:
            return np.zeros((0, dx)), np.zeros((0, dx, dx))
        X = np.array([r.x for r in recs])
        P = np.array([r.P for r in recs])
        dts = t - np.array([r.last_update_s for r in recs])
        go = dts > 0
        if np.any(go):
            F = self.motion.F_batch(dts[go])
            X[go] = np.einsum("nij,nj->ni", F, X[go])                       # x = F x
            P[go] = F @ P[go] @ np.swapaxes(F, 1, 2) + self.motion.Q_batch(dts[go])  # FPF'+Q
        return X, P

    def _resolve_visited(self, visited, recs, x_t) -> np.ndarray:
        n = len(recs)
        if visited is None:
            return np.ones(n, dtype=bool)
        if callable(visited):
            pidx = list(self.motion.position_index)
            mask = np.asarray(visited(x_t[:, pidx].reshape(n, 2)))
            if mask.shape != (n,) or mask.dtype != bool:
                raise ValueError(
                    f"visited(positions) must return a bool array of shape ({n},), got "
                    f"{mask.dtype} {mask.shape}"
                )
            return mask
        ids = set(int(i) for i in visited)
        unknown = ids - {r.track_id for r in recs}
        if unknown:
            raise ValueError(f"visited names unknown track ids {sorted(unknown)}")
        return np.array([r.track_id in ids for r in recs], dtype=bool)

    def _snapshot(self, r: _Record, x: np.ndarray, P: np.ndarray) -> Track:
        t = self.time_s
        post = None
        names: tuple[str, ...] = ()
        if self.classifier is not None:
            vi = list(self.motion.velocity_index)
            post = self.classifier.posterior(r.rcs_ll, x[vi], P[np.ix_(vi, vi)])
            names = self.classifier.names
        return Track(
            track_id=r.track_id, status=r.status, time_s=t, x=x, P=P,
            position_index=tuple(self.motion.position_index),
            velocity_index=tuple(self.motion.velocity_index),
            last_update_s=r.last_update_s, hits=r.hits, opportunities=r.opportunities,
            consecutive_misses=r.consecutive_misses, class_names=names,
            class_posterior=post, innovation=r.y, innovation_cov=r.S, nis=r.nis,
        )
