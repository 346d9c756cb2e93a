"""Tracking accuracy and speed against Stone Soup's GNN tracker, on identical detections.

    python benchmarks/bench_tracking.py [--quick]

Stone Soup is a benchmark-time peer only (``pip install stonesoup``), never a dependency of
mfrsim; without it the script says so and evaluates ours alone.

Scene (one per seed; both trackers get the same detections): a radar at the origin, N
targets uniform in a 20-150 km annulus flying straight lines at 50-300 m/s, one scan every
2 s, P_D = 0.9, Poisson clutter (mean N/2 + 5 per scan) uniform over the annulus, polar
noise sigma_az = 2 mrad, sigma_r = 20 m. The shared scene is N = 15 targets, 50 scans, over
SEEDS (>= 5) seeded scenes.

Like for like: both get azimuth and range only (no range-rate) with the same sigmas, and
run an EKF on (azimuth, range), the same CV motion model (continuous white-noise
acceleration, q = Q_DENSITY: ours ``tracking.ContinuousConstantVelocity``, the peer's
``ConstantVelocity``), the same velocity prior for a new track (std SPEED_STD per axis), a
chi^2 gate P_G = 0.999 on the squared Mahalanobis distance, GNN by 2-D assignment with
confirmed tracks first, 2-of-3 confirmation and deletion after 3 missed scans. Ours:
``tracking.Tracker`` with ``PolarEKF(range_rate="ignore")`` and the speed gate for
single-hit tracks at the scene's top speed (``MeasurementInitiator(max_speed_mps=300)``).
Peer: Stone Soup's ``MultiTargetTracker`` with ``DetectionKDTreeGNN2D`` (its k-d-tree GNN)
over a ``DistanceHypothesiser(Mahalanobis, missed_distance=sqrt(gamma))``,
``ExtendedKalmanPredictor/Updater`` with ``CartesianToBearingRange``,
``MultiMeasurementInitiator(min_points=2)`` holding tracks with ``UpdateTimeStepsDeleter(2)``
(= 2 hits in the first 3 scans; it sees only the detections the confirmed tracks left) and
``UpdateTimeStepsDeleter(3)`` for confirmed tracks. The gates that differ: ours has the
speed gate, the peer's k-d tree pre-gates with radius PEER_KDTREE_M in its (bearing, range)
space, in effect a +-2 km range window. Both are also run without them (accuracy rows
"no speed gate", "no k-d pre-gate"): then the two trackers implement the same logic.

Accuracy (per scan, confirmed tracks against the truth at the scan time, then averaged over
scans and scenes; tracking.metrics, cross-checked against Stone Soup's own OSPA on one
scene): OSPA and GOSPA (alpha = 2) with cut-off c = C_M and order p = P; false tracks per
scan = confirmed tracks not paired with a truth at distance < c by GOSPA's optimal
assignment; missed targets per scan likewise; track breaks = times a truth's paired track
id changes (tracking.track_breaks).

Speed: CPU time (``time.process_time``; both trackers single-threaded, robust to other work
on a shared machine) of whole runs over the scans, paired and interleaved (ours, peer, ours,
peer, ... on the same scene, the order alternated per repeat), REPEATS >= 5 repeats; we
print medians, the spread (min-max) and the median (and range) of the per-pair ratios.
Sizes: the shared scene (15 targets, 50 scans, 5 scenes) and 100 targets (20 scans, 3
scenes) for both; 1000 targets (10 scans) for ours only: there one Stone Soup scan takes
seconds, and one timed step of it would be no comparison.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import chi2  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import tracking  # noqa: E402

DT_S, SIG_AZ, SIG_R, SIG_RR, PD, GATE_P = 2.0, 2e-3, 20.0, 1.0, 0.9, 0.999
R_MIN_M, R_MAX_M = 20e3, 150e3
#: Process-noise level q shared by both trackers [m^2/s^3].
Q_DENSITY = 1.0
#: Prior std of each velocity component of a new track, both trackers [m/s].
SPEED_STD = 300.0
#: OSPA/GOSPA cut-off [m] and order.
C_M, P = 1000.0, 2.0
SEEDS = (1, 2, 3, 4, 5)
REPEATS = 5
#: Radius of the peer's k-d-tree pre-gate in its (bearing, range) detection space [m]
#: (in effect a +-2 km range window).
PEER_KDTREE_M = 2000.0
#: The fastest target of the scene [m/s]: our speed gate for single-hit tracks.
MAX_SPEED = 300.0


@dataclass(frozen=True)
class Scene:
    """truth[k] (N, 2) positions at scan k; scans[k] (time, (M, 3) [az, r, rdot]);
    labels[k] (M,) the truth index of each detection, -1 for clutter."""

    truth: list
    scans: list
    labels: list


def scene(n_targets: int, n_scans: int, rng: np.random.Generator) -> Scene:
    r = np.sqrt(rng.uniform(R_MIN_M**2, R_MAX_M**2, n_targets))
    a = rng.uniform(-np.pi, np.pi, n_targets)
    pos = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    h = rng.uniform(-np.pi, np.pi, n_targets)
    vel = rng.uniform(50, 300, n_targets)[:, None] * np.stack([np.cos(h), np.sin(h)], 1)
    truth, scans, labels = [], [], []
    for k in range(n_scans):
        t = DT_S * (k + 1)
        p = pos + vel * t
        truth.append(p)
        det = rng.random(n_targets) < PD
        rr = np.hypot(p[det, 0], p[det, 1])
        z = np.stack(
            [
                np.arctan2(p[det, 1], p[det, 0]) + SIG_AZ * rng.standard_normal(det.sum()),
                rr + SIG_R * rng.standard_normal(det.sum()),
                np.einsum("ij,ij->i", p[det], vel[det]) / rr
                + SIG_RR * rng.standard_normal(det.sum()),
            ],
            1,
        )
        nc = rng.poisson(n_targets / 2 + 5)
        cr = np.sqrt(rng.uniform(R_MIN_M**2, R_MAX_M**2, nc))
        c = np.stack([rng.uniform(-np.pi, np.pi, nc), cr, rng.uniform(-300, 300, nc)], 1)
        allz = np.concatenate([z, c])
        lab = np.concatenate([np.flatnonzero(det), np.full(nc, -1)])
        perm = rng.permutation(len(allz))
        scans.append((t, allz[perm]))
        labels.append(lab[perm])
    return Scene(truth, scans, labels)


# ------------------------------------------------------------------------------ trackers


def ours_frames(sc: Scene):
    """Measurements per scan (azimuth and range only, as the peer gets), built untimed."""
    return [
        (
            t,
            [
                tracking.Measurement(
                    range_m=row[1],
                    azimuth_rad=row[0],
                    time_s=t,
                    sigma_range_m=SIG_R,
                    sigma_azimuth_rad=SIG_AZ,
                )
                for row in z
            ],
        )
        for t, z in sc.scans
    ]


def make_ours(*, max_speed_mps: float = MAX_SPEED) -> tracking.Tracker:
    return tracking.Tracker(
        measurement_model=tracking.PolarEKF(range_rate="ignore"),
        motion=tracking.ContinuousConstantVelocity(q_density_m2ps3=Q_DENSITY),
        associator=tracking.GNNAssociator(gate_probability=GATE_P),
        initiator=tracking.MeasurementInitiator(
            speed_std_mps=SPEED_STD, max_speed_mps=max_speed_mps
        ),
        management=tracking.TrackManagement(confirm_m=2, confirm_n=3, max_misses=3),
    )


def run_ours(frames, **kw):
    """Per scan: confirmed positions (k, 2) and ids (k,); total CPU time [s]."""
    tr = make_ours(**kw)
    out = []
    t0 = time.process_time()
    for t, meas in frames:
        out.append([x for x in tr.step(meas, t) if x.status == "confirmed"])
    cpu = time.process_time() - t0
    est = [
        (np.array([x.position_m for x in o]).reshape(-1, 2), np.array([x.track_id for x in o]))
        for o in out
    ]
    return est, cpu


def peer_frames(sc: Scene):
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import StateVector

    mm = _peer_measurement_model()
    t0 = datetime.datetime(2026, 1, 1)
    frames = []
    for t, z in sc.scans:
        ts = t0 + datetime.timedelta(seconds=float(t))
        dets = {
            Detection(StateVector([row[0], row[1]]), timestamp=ts, measurement_model=mm)
            for row in z
        }
        frames.append((ts, dets))
    return frames


def _peer_measurement_model():
    from stonesoup.models.measurement.nonlinear import CartesianToBearingRange

    return CartesianToBearingRange(
        ndim_state=4, mapping=(0, 2), noise_covar=np.diag([SIG_AZ**2, SIG_R**2])
    )


def run_peer(frames, *, kdtree_m: float = PEER_KDTREE_M):
    """Stone Soup on the same scans: per scan positions (k, 2) and ids; CPU time [s]."""
    from stonesoup.dataassociator.tree import DetectionKDTreeGNN2D
    from stonesoup.deleter.time import UpdateTimeStepsDeleter
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.initiator.simple import MultiMeasurementInitiator
    from stonesoup.measures import Mahalanobis
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.kalman import ExtendedKalmanPredictor
    from stonesoup.tracker.simple import MultiTargetTracker
    from stonesoup.types.state import GaussianState, StateVector
    from stonesoup.updater.kalman import ExtendedKalmanUpdater

    mm = _peer_measurement_model()
    trans = CombinedLinearGaussianTransitionModel(
        [ConstantVelocity(Q_DENSITY), ConstantVelocity(Q_DENSITY)]
    )
    predictor = ExtendedKalmanPredictor(trans)
    updater = ExtendedKalmanUpdater(mm)
    hyp = DistanceHypothesiser(
        predictor,
        updater,
        measure=Mahalanobis(),
        missed_distance=float(np.sqrt(chi2.ppf(GATE_P, 2))),
    )

    def associator():
        return DetectionKDTreeGNN2D(
            hypothesiser=hyp, predictor=predictor, updater=updater, max_distance=kdtree_m
        )

    prior = GaussianState(StateVector([0, 0, 0, 0]), np.diag([0, SPEED_STD**2, 0, SPEED_STD**2]))
    initiator = MultiMeasurementInitiator(
        prior_state=prior,
        measurement_model=mm,
        deleter=UpdateTimeStepsDeleter(2),
        data_associator=associator(),
        updater=updater,
        min_points=2,
    )
    tracker = MultiTargetTracker(
        initiator=initiator,
        deleter=UpdateTimeStepsDeleter(time_steps_since_update=3),
        detector=frames,
        data_associator=associator(),
        updater=updater,
    )
    out = []
    t0 = time.process_time()
    for _, tracks in tracker:  # Track objects grow later: read their state now
        out.append([(x.id, x.state_vector[0, 0], x.state_vector[2, 0]) for x in tracks])
    cpu = time.process_time() - t0
    est = [
        (np.array([(a, b) for _, a, b in o], float).reshape(-1, 2), np.array([i for i, _, _ in o]))
        for o in out
    ]
    return est, cpu


# ------------------------------------------------------------------------------ accuracy


@dataclass(frozen=True)
class Accuracy:
    """Means over scans (then scenes); the GOSPA^p parts are in km^p."""

    ospa_m: float
    gospa_m: float
    false_per_scan: float
    missed_per_scan: float
    breaks: float
    loc_kmp: float
    missed_kmp: float
    false_kmp: float


def accuracy(truth, est) -> Accuracy:
    """Mean OSPA / GOSPA over scans, false and missed per scan, track breaks."""
    rows = []
    for X, (Y, _) in zip(truth, est, strict=True):
        g = tracking.gospa_decomposition(X, Y, C_M, P)
        rows.append(
            (tracking.ospa(X, Y, C_M, P), g.distance, g.n_false, g.n_missed)
            + (g.localisation / 1e3**P, g.missed / 1e3**P, g.false / 1e3**P)
        )
    m = np.mean(rows, 0)
    breaks = tracking.track_breaks(truth, [Y for Y, _ in est], [i for _, i in est], threshold_m=C_M)
    return Accuracy(m[0], m[1], m[2], m[3], float(breaks), m[4], m[5], m[6])


def stonesoup_ospa_check(truth, est) -> float:
    """Largest |ours - Stone Soup's| OSPA over the scans of one scene."""
    from stonesoup.metricgenerator.ospametric import OSPAMetric
    from stonesoup.types.state import State, StateVector

    m = OSPAMetric(c=C_M, p=P)
    worst = 0.0
    for X, (Y, _) in zip(truth, est, strict=True):
        sx = [State(StateVector([x[0], x[1]])) for x in X]
        sy = [State(StateVector([y[0], y[1]])) for y in Y]
        ss = float(m.compute_OSPA_distance(sy, sx).value)
        worst = max(worst, abs(ss - tracking.ospa(X, Y, C_M, P)))
    return worst


# ------------------------------------------------------------------------------ main


def _have_peer() -> bool:
    try:
        import stonesoup  # noqa: F401
    except ImportError:
        return False
    return True


def _mean_acc(rows: list[Accuracy]) -> Accuracy:
    return Accuracy(
        *(float(np.mean([getattr(a, f) for a in rows])) for f in Accuracy.__dataclass_fields__)
    )


def _scenes(n_targets, n_scans, seeds):
    return [scene(n_targets, n_scans, np.random.default_rng(s)) for s in seeds]


def paired(scenes, repeats, have_peer):
    """Accuracy of each tracker (per scene) and CPU s per run, (scenes, repeats) arrays;
    ours and the peer alternate on the same scene, the order swapped every repeat."""
    acc = {"ours": [], "peer": []}
    t = {"ours": np.zeros((len(scenes), repeats)), "peer": np.zeros((len(scenes), repeats))}
    for k, sc in enumerate(scenes):
        frames = {"ours": ours_frames(sc), "peer": peer_frames(sc) if have_peer else None}
        run = {"ours": run_ours, "peer": run_peer}
        for r in range(repeats):
            for who in ("ours", "peer") if r % 2 == 0 else ("peer", "ours"):
                if who == "peer" and not have_peer:
                    continue
                est, t[who][k, r] = run[who](frames[who])
                if r == 0:
                    acc[who].append(accuracy(sc.truth, est))
    return acc, t


HEADER = (
    f"{'N':>4} {'scans':>5} {'scenes':>6} {'tracker':<28} {'OSPA m':>7} {'GOSPA m':>8} "
    f"{'loc/miss/false km^2':>20} {'false/scan':>10} {'missed/scan':>11} {'breaks':>6} "
    f"{'CPU s/run':>22}"
)


def _row(n, k, n_sc, who, a: Accuracy, t=None) -> str:
    parts = f"{a.loc_kmp:.3f}/{a.missed_kmp:.3f}/{a.false_kmp:.3f}"
    cpu = f"{np.median(t):8.3f} [{t.min():.3f}-{t.max():.3f}]" if t is not None else "-"
    return (
        f"{n:4d} {k:5d} {n_sc:6d} {who:<28} {a.ospa_m:7.1f} {a.gospa_m:8.1f} {parts:>20} "
        f"{a.false_per_scan:10.3f} {a.missed_per_scan:11.3f} {a.breaks:6.1f} {cpu:>22}"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer scans and repeats (smoke run)")
    args = ap.parse_args()
    have_peer = _have_peer()
    if not have_peer:
        print("Stone Soup is not installed (pip install stonesoup): peer skipped.")
    # (targets, scans, seeds, repeats); the first row is the shared scene
    plan = [(15, 50, SEEDS, REPEATS), (100, 20, SEEDS[:3], REPEATS)]
    if args.quick:
        plan = [(15, 12, SEEDS[:2], 2), (100, 5, SEEDS[:1], 2)]
    print(
        f"OSPA/GOSPA: c = {C_M:.0f} m, p = {P:.0f}, GOSPA alpha = 2 (GOSPA^2 = loc + miss + "
        "false, per scan); means over scans and scenes; breaks per scene; CPU s per run "
        "over all scans: median [min-max] over scenes x repeats"
    )
    print(HEADER)
    for i, (n, k, seeds, reps) in enumerate(plan):
        scenes = _scenes(n, k, seeds)
        acc, t = paired(scenes, reps, have_peer)
        ours = f"mfrsim (speed gate {MAX_SPEED:.0f} m/s)"
        print(_row(n, k, len(seeds), ours, _mean_acc(acc["ours"]), t["ours"]), flush=True)
        if have_peer:
            peer = f"Stone Soup (k-d {PEER_KDTREE_M / 1e3:.0f} km)"
            print(_row(n, k, len(seeds), peer, _mean_acc(acc["peer"]), t["peer"]), flush=True)
        if i == 0:  # the ablations, accuracy only: what each gate is worth
            a = [
                accuracy(sc.truth, run_ours(ours_frames(sc), max_speed_mps=np.inf)[0])
                for sc in scenes
            ]
            print(_row(n, k, len(seeds), "mfrsim, no speed gate", _mean_acc(a)), flush=True)
            if have_peer:
                a = [
                    accuracy(sc.truth, run_peer(peer_frames(sc), kdtree_m=np.inf)[0])
                    for sc in scenes
                ]
                print(_row(n, k, len(seeds), "Stone Soup, no k-d pre-gate", _mean_acc(a)))
        if have_peer:
            ratio = (t["peer"] / t["ours"]).ravel()
            print(
                f"{'':>4} speed, Stone Soup CPU / mfrsim CPU, paired: median "
                f"{np.median(ratio):.1f}x [{ratio.min():.1f}-{ratio.max():.1f}] over "
                f"{ratio.size} pairs",
                flush=True,
            )
    n, k = (1000, 10) if not args.quick else (1000, 3)
    acc, t = paired(_scenes(n, k, SEEDS[:1]), 3 if not args.quick else 1, False)
    print(
        _row(n, k, 1, "mfrsim (peer not run)", _mean_acc(acc["ours"]), t["ours"]),
        f"  {k / np.median(t['ours']):.1f} scans/s",
    )
    if have_peer:
        sc = scenes_0 = _scenes(15, plan[0][1], SEEDS[:1])[0]
        est, _ = run_ours(ours_frames(scenes_0))
        print(
            f"cross-check: |tracking.ospa - Stone Soup OSPAMetric| <= "
            f"{stonesoup_ospa_check(sc.truth, est):.1e} m over the scans of seed {SEEDS[0]}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
