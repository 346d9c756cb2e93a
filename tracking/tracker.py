r"""Multi-target tracker: gating, GNN association, Kalman updates, M-of-N, deletion.

One verb, :meth:`Tracker.step` (measurements of one dwell / scan / epoch, time t). Parts
are passed to the constructor (Stone Soup style): the motion model, the measurement model
(EKF in polar or converted-measurement KF), the associator, the initiator, the
track-management rules and the classifier. The tracker never branches on a part's type:
the motion model predicts and builds initial states, the measurement model gives gate
innovations and Kalman updates, the management rules confirm and delete.

Per step (each a method below, or a function of :mod:`tracking.gating`):
1. validate everything (t > previous t, each measurement time in (t_prev, t], finite
   numbers, covariances); nothing is changed if anything is wrong;
2. predict each track from its *last update* to each measurement time (one interval;
   the discrete-white-noise model is not time-consistent, so coasts are never chained)
   -- :meth:`Tracker._predict_all`;
3. gate (chi^2 on the innovation, with a conservative k-d-tree pre-gate in Cartesian
   space; :func:`tracking.gating.gate`; tracks with only their initiating hit also pass
   the initiator's speed gate, :func:`tracking.gating.speed_gate`) and assign by GNN
   (:mod:`tracking.association`);
4. update assigned tracks with filterpy (:meth:`Tracker._update`), count a miss for every
   unassigned track the dwell looked at (``visited``), coast the others, and add the RCS
   evidence of the classifier (:meth:`Tracker._scored`);
5. confirm tentative tracks with M hits in their first N opportunities, delete tentative
   tracks that can no longer make it, confirmed tracks after ``max_misses`` consecutive
   misses, and any track whose predicted position std exceeds ``max_position_std_m``
   (:class:`tracking.management.TrackManagement`, :meth:`Tracker._deleted`);
6. start a tentative track on each unassigned measurement (optionally only those outside
   every confirmed track's gate, :func:`tracking.gating.inside_confirmed_gates`;
   :meth:`Tracker._initiate`); track ids are 1, 2, 3, ... in order of creation, and within
   a step in measurement order, so runs are reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .association import GNNAssociator
from .classify import BayesClassifier
from .filters import KalmanUpdate, MeasurementArrays, MeasurementModel, PolarEKF, mahalanobis_sq
from .gating import gate, inside_confirmed_gates, speed_gate
from .management import MeasurementInitiator as MeasurementInitiator
from .management import Status
from .management import TrackManagement as TrackManagement
from .measurement import Measurement
from .models import ConstantVelocity, MotionModel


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


@dataclass(slots=True)
class _Record:
    """A track between steps: its last posterior and its counters. Never changed once made
    (a step makes new records); not frozen only because a frozen __init__ costs ~3 us more
    per track and step."""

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


def _check_posteriors(updates: dict[int, KalmanUpdate], recs: list[_Record]) -> None:
    """Raise if an update left a non-finite or non-PSD covariance."""
    Ps = np.array([u.P for u in updates.values()])
    if not np.all(np.isfinite(Ps)) or np.linalg.eigvalsh(Ps)[:, 0].min() < -1e-9 * (
        np.abs(Ps).max()
    ):
        bad = [
            recs[i].track_id
            for i, u in updates.items()
            if not np.all(np.isfinite(u.P)) or np.linalg.eigvalsh(u.P)[0] < 0
        ]
        raise ValueError(f"update left a non-PSD covariance on tracks {bad}")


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
        if not isinstance(self.measurement_model, MeasurementModel):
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
        ma = MeasurementArrays.from_measurements(meas) if meas else None
        if ma is not None:
            ma.check(meas)
        recs = list(self._records.values())
        # predicted positions at t, for `visited` and deletion by covariance growth
        x_t, P_t = self._predict_all(recs, t)
        visited_mask = self._resolve_visited(visited, recs, x_t)
        gated = gate(
            ma,
            t,
            x_t,
            P_t,
            lambda tau: self._predict_all(recs, tau),
            self.motion,
            self.measurement_model,
            self.associator,
        )
        if ma is not None and recs and math.isfinite(self.initiator.max_speed_mps):
            gated = speed_gate(
                gated,
                np.array([r.hits == 1 for r in recs], dtype=bool),
                np.array([r.x for r in recs]),
                np.array([r.P for r in recs]),
                np.array([r.last_update_s for r in recs]),
                ma,
                self.motion,
                self.initiator.max_speed_mps,
                self.associator.threshold(2),
            )
        rank = None
        if self.associator.confirmed_first:
            rank = np.array([r.status != "confirmed" for r in recs], dtype=int)
        pairs = self.associator.assign(
            len(recs), len(meas), gated.track, gated.meas, gated.d2, gated.dim, rank=rank
        )
        updates = self._update(recs, meas, ma, pairs)  # computed aside; committed below
        assigned = dict(pairs)
        kept, deleted = {}, []
        for k, rec in enumerate(recs):
            m = meas[assigned[k]] if k in assigned else None
            r = self._scored(rec, updates.get(k), m, bool(visited_mask[k]))
            if self._deleted(r, P_t[k], updated=k in assigned):
                deleted.append(r.track_id)
            else:
                kept[r.track_id] = r
        blocked = set()
        if self.initiator.exclude_gated_by_confirmed:
            confirmed = np.array([r.status == "confirmed" for r in recs], dtype=bool)
            blocked = inside_confirmed_gates(gated, confirmed, self.associator)
        born = self._initiate(meas, ma, set(assigned.values()), blocked)
        # ---- commit ------------------------------------------------------------------
        self._records = kept | {r.track_id: r for r in born}
        self._next_id += len(born)
        self.time_s = t
        self.deleted_ids = tuple(deleted)
        return self.tracks

    # ------------------------------------------------------------------ steps

    def _predict_all(self, recs: list[_Record], t: float) -> tuple[np.ndarray, np.ndarray]:
        """Predict: all tracks from their last update to t, (n, dx) and (n, dx, dx)."""
        dx = self.motion.dim_x
        if not recs:
            return np.zeros((0, dx)), np.zeros((0, dx, dx))
        X = np.array([r.x for r in recs])
        P = np.array([r.P for r in recs])
        dts = t - np.array([r.last_update_s for r in recs])
        go = dts > 0
        if np.any(go):
            X[go], P[go] = self.motion.predict_batch(X[go], P[go], dts[go])
        return X, P

    def _update(self, recs, meas, ma, pairs) -> dict[int, KalmanUpdate]:
        """Update: each assigned track (by index) predicted to its measurement and updated."""
        if not pairs:
            return {}
        motion = self.motion
        dts = np.array([meas[j].time_s - recs[i].last_update_s for i, j in pairs])
        ia = np.array([i for i, _ in pairs])
        ja = np.array([j for _, j in pairs])
        xp, Pp = motion.predict_batch(
            np.array([recs[i].x for i in ia]), np.array([recs[i].P for i in ia]), dts
        )
        res = self.measurement_model.update_batch(
            xp, Pp, ma, ja, motion.position_index, motion.velocity_index
        )
        updates = dict(zip(ia.tolist(), res, strict=True))
        _check_posteriors(updates, recs)
        return updates

    def _scored(
        self, rec: _Record, update: KalmanUpdate | None, m: Measurement | None, visited: bool
    ) -> _Record:
        """A record after this step: a hit (updated, RCS evidence added), a miss (visited,
        unassigned) or a coast; then confirmed if it reached M of N."""
        x, P, last_s, rcs_ll = rec.x, rec.P, rec.last_update_s, rec.rcs_ll
        hits, opportunities, misses = rec.hits, rec.opportunities, rec.consecutive_misses
        y = S = nis = None
        if update is not None:
            x, P, last_s = update.x, update.P, m.time_s
            y, S = np.asarray(update.y, float).ravel(), np.asarray(update.S, float)
            nis = float(mahalanobis_sq(y[None], S[None])[0])
            hits, opportunities, misses = hits + 1, opportunities + 1, 0
            rcs = self._rcs_evidence(m)
            rcs_ll = rcs_ll if rcs is None else rcs_ll + rcs
        elif visited:
            opportunities, misses = opportunities + 1, misses + 1
        status = self.management.status(rec.status, hits, opportunities)
        return _Record(
            rec.track_id, x, P, last_s, status, hits, opportunities, misses, rcs_ll, y, S, nis
        )

    def _deleted(self, r: _Record, P_t: np.ndarray, *, updated: bool) -> bool:
        """Delete: by the M-of-N and miss rules, or (when not updated) by the spread of the
        covariance P_t predicted to the step time."""
        mg = self.management
        if mg.deletes(r.status, r.hits, r.opportunities, r.consecutive_misses):
            return True
        return not updated and mg.deletes_spread(P_t, self.motion.position_index)

    def _initiate(self, meas, ma, assigned: set[int], blocked: set[int]) -> list[_Record]:
        """Initiate: a new record on each measurement neither assigned nor blocked, with
        ids from ``_next_id`` in measurement order."""
        start = [j for j in range(len(meas)) if j not in assigned and j not in blocked]
        if not start:
            return []
        X0, P0 = self.initiator.initiate_batch(ma.take(start), self.motion)
        pd = np.linalg.eigvalsh(P0)[:, 0] > 0
        if not pd.all():
            bad = start[int(np.flatnonzero(~pd)[0])]
            raise ValueError(
                f"initial covariance from measurement {bad} is not positive "
                f"definite: {P0[int(np.flatnonzero(~pd)[0])]!r}"
            )
        status = self.management.initial_status
        n_classes = len(self.classifier.classes) if self.classifier is not None else 0
        out = []
        for q, j in enumerate(start):
            rcs = self._rcs_evidence(meas[j])
            out.append(
                _Record(
                    self._next_id + q,
                    X0[q],
                    P0[q],
                    meas[j].time_s,
                    status,
                    1,
                    1,
                    0,
                    np.zeros(n_classes) if rcs is None else rcs,
                )
            )
        return out

    def _rcs_evidence(self, m: Measurement) -> np.ndarray | None:
        """Classify: log-likelihood (C,) of the measurement's RCS under each class, or None."""
        if self.classifier is None or m.rcs_m2 is None:
            return None
        return self.classifier.rcs_log_likelihood(m.rcs_m2)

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
            self.measurement_model.check_measurement(m, k)
        return meas, t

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
        """The public view of a record predicted to the step time; classify it."""
        t = self.time_s
        post = None
        names: tuple[str, ...] = ()
        if self.classifier is not None:
            vi = list(self.motion.velocity_index)
            post = self.classifier.posterior(r.rcs_ll, x[vi], P[np.ix_(vi, vi)])
            names = self.classifier.names
        return Track(
            track_id=r.track_id,
            status=r.status,
            time_s=t,
            x=x,
            P=P,
            position_index=tuple(self.motion.position_index),
            velocity_index=tuple(self.motion.velocity_index),
            last_update_s=r.last_update_s,
            hits=r.hits,
            opportunities=r.opportunities,
            consecutive_misses=r.consecutive_misses,
            class_names=names,
            class_posterior=post,
            innovation=r.y,
            innovation_cov=r.S,
            nis=r.nis,
        )
