"""Tracker steps per second, 10 / 100 / 1000 targets with clutter, against Stone Soup's GNN.

    python benchmarks/bench_tracking.py [--quick]

Scene (identical detections for both trackers, generated once per size from a seed): a
radar at the origin, targets uniform in a 20-150 km annulus, straight lines at 50-300 m/s,
one scan every 2 s, P_D = 0.9, Poisson clutter (mean N/2 + 5 per scan) uniform over the
annulus, polar noise sigma_az = 2 mrad, sigma_r = 20 m.

Like for like: both run an EKF on (azimuth, range), CV motion, chi^2 gate P_G = 0.999 on
the squared Mahalanobis distance, GNN by 2-D assignment, a 2-hit initiation stage and
deletion after 3 missed scans. Ours: ``tracking.Tracker(PolarEKF(range_rate="ignore"))``
(and, for reference, with range-rate in the update). Peer: Stone Soup's
``MultiTargetTracker`` with ``DetectionKDTreeGNN2D`` (its k-d-tree GNN, the fastest of its
GNN associators) over a ``DistanceHypothesiser(Mahalanobis, missed_distance=sqrt(gamma))``,
``ExtendedKalmanPredictor/Updater``, ``MultiMeasurementInitiator(min_points=2)`` and
``UpdateTimeStepsDeleter(3)``. Differences that remain: Stone Soup's ConstantVelocity has
continuous-white-noise Q (ours discrete, filterpy), and its k-d tree pre-gates in
(bearing, range) space with a fixed radius. Timed: the CPU time of the process
(``time.process_time``; both trackers are single-threaded, and CPU time is robust to the
other work on a shared 2-core machine) of each step after the first two (initiation),
median over steps; steps/s = 1 / median.
Stone Soup is a benchmark-time peer only (``pip install stonesoup``), never a dependency.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import chi2  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import tracking  # noqa: E402

DT_S, SIG_AZ, SIG_R, SIG_RR, PD, GATE_P = 2.0, 2e-3, 20.0, 1.0, 0.9, 0.999


def scene(n_targets: int, n_scans: int, rng: np.random.Generator):
    """Per scan: (time_s, array (k, 3) of [azimuth, range, range_rate]) with clutter."""
    r = np.sqrt(rng.uniform(20e3**2, 150e3**2, n_targets))
    a = rng.uniform(-np.pi, np.pi, n_targets)
    pos = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    h = rng.uniform(-np.pi, np.pi, n_targets)
    vel = rng.uniform(50, 300, n_targets)[:, None] * np.stack([np.cos(h), np.sin(h)], 1)
    scans = []
    for k in range(n_scans):
        t = DT_S * (k + 1)
        p = pos + vel * t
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
        cr = np.sqrt(rng.uniform(20e3**2, 150e3**2, nc))
        c = np.stack([rng.uniform(-np.pi, np.pi, nc), cr, rng.uniform(-300, 300, nc)], 1)
        allz = np.concatenate([z, c])
        scans.append((t, allz[rng.permutation(len(allz))]))
    return scans


def run_ours(scans, *, range_rate: str):
    tr = tracking.Tracker(
        measurement_model=tracking.PolarEKF(range_rate=range_rate),
        motion=tracking.ConstantVelocity(accel_std_mps2=1.0),
        associator=tracking.GNNAssociator(gate_probability=GATE_P),
        management=tracking.TrackManagement(confirm_m=2, confirm_n=3, max_misses=3),
    )
    frames = [
        (
            t,
            [
                tracking.Measurement(
                    range_m=row[1],
                    azimuth_rad=row[0],
                    range_rate_mps=row[2],
                    time_s=t,
                    sigma_range_m=SIG_R,
                    sigma_azimuth_rad=SIG_AZ,
                    sigma_range_rate_mps=SIG_RR,
                )
                for row in z
            ],
        )
        for t, z in scans
    ]  # built untimed, like the peer's Detections
    times, n_conf = [], []
    for t, meas in frames:
        t0 = time.process_time()
        out = tr.step(meas, t)
        times.append(time.process_time() - t0)
        n_conf.append(sum(x.status == "confirmed" for x in out))
    return times, n_conf


def run_stonesoup(scans):
    from stonesoup.dataassociator.tree import DetectionKDTreeGNN2D
    from stonesoup.deleter.time import UpdateTimeStepsDeleter
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.initiator.simple import MultiMeasurementInitiator
    from stonesoup.measures import Mahalanobis
    from stonesoup.models.measurement.nonlinear import CartesianToBearingRange
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.kalman import ExtendedKalmanPredictor
    from stonesoup.tracker.simple import MultiTargetTracker
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import GaussianState, StateVector
    from stonesoup.updater.kalman import ExtendedKalmanUpdater

    trans = CombinedLinearGaussianTransitionModel([ConstantVelocity(1.0), ConstantVelocity(1.0)])
    mm = CartesianToBearingRange(
        ndim_state=4, mapping=(0, 2), noise_covar=np.diag([SIG_AZ**2, SIG_R**2])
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
            hypothesiser=hyp, predictor=predictor, updater=updater, max_distance=2000.0
        )

    deleter = UpdateTimeStepsDeleter(time_steps_since_update=3)
    prior = GaussianState(StateVector([0, 0, 0, 0]), np.diag([0, 300.0**2, 0, 300.0**2]))
    initiator = MultiMeasurementInitiator(
        prior_state=prior,
        measurement_model=mm,
        deleter=UpdateTimeStepsDeleter(2),
        data_associator=associator(),
        updater=updater,
        min_points=2,
    )
    t0 = datetime.datetime(2026, 1, 1)
    frames = []
    for t, z in scans:
        ts = t0 + datetime.timedelta(seconds=float(t))
        frames.append(
            (
                ts,
                {
                    Detection(StateVector([row[0], row[1]]), timestamp=ts, measurement_model=mm)
                    for row in z
                },
            )
        )
    tracker = MultiTargetTracker(
        initiator=initiator,
        deleter=deleter,
        detector=frames,
        data_associator=associator(),
        updater=updater,
    )
    it = iter(tracker)
    times = []
    for _ in frames:
        s = time.process_time()
        _, tracks = next(it)
        times.append(time.process_time() - s)
    return times, len(tracks)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer scans (smoke run)")
    args = ap.parse_args()
    try:
        import stonesoup  # noqa: F401

        have_peer = True
    except ImportError:
        have_peer = False
        print(
            "Stone Soup is not installed (pip install stonesoup): peer skipped, "
            "only our tracker is timed."
        )
    plan = {10: (12, 12), 100: (10, 6), 1000: (6, 4)}  # n: (our scans, peer scans)
    if args.quick:
        plan = {10: (5, 5), 100: (4, 4), 1000: (4, 3)}
    print(
        f"{'targets':>8} {'detections/scan':>16} {'ours (no rdot)':>15} {'ours (rdot)':>12} "
        f"{'Stone Soup':>11} {'ratio':>7}   confirmed ours / peer"
    )
    for n, (n_ours, n_peer) in plan.items():
        rng = np.random.default_rng(n)
        scans = scene(n, max(n_ours, n_peer), rng)
        dets = np.mean([len(z) for _, z in scans])
        t_ours, c_ours = run_ours(scans[:n_ours], range_rate="ignore")
        t_rr, _ = run_ours(scans[:n_ours], range_rate="update")
        ours = 1.0 / np.median(t_ours[2:])
        ours_rr = 1.0 / np.median(t_rr[2:])
        if have_peer:
            t_ss, c_ss = run_stonesoup(scans[:n_peer])
            peer = 1.0 / np.median(t_ss[2:])
            peer_s, ratio = f"{peer:11.2f}", f"{ours / peer:7.1f}"
            conf = f"{c_ours[n_peer - 1]} / {c_ss} after scan {n_peer}"
        else:
            peer_s, ratio = f"{'skipped':>11}", f"{'-':>7}"
            conf = f"{c_ours[-1]} / - after scan {n_ours}"
        print(
            f"{n:8d} {dets:16.0f} {ours:15.2f} {ours_rr:12.2f} {peer_s} {ratio}   {conf}",
            flush=True,
        )
    print(
        "steps/s = 1 / median CPU time of a step over scans 3..; ratio = ours (no rdot) "
        "/ Stone Soup"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
