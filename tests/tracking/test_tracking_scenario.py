"""A multi-target scene with missed detections and clutter, scored by the package's metrics.

8 well-separated targets, P_D = 0.9, Poisson clutter (mean 5 per scan) over a 20-150 km
annulus, 40 scans 2 s apart. Expected behaviour and why the bounds hold:
* a confirmed track dies only after 3 consecutive misses, probability 0.1^3 per scan and
  track, so over 8 x 35 track-scans about 0.3 losses are expected: completeness after the
  confirmation delay must be >= 0.95 (it fails if tracks are lost or never confirmed);
* a false track needs 2 clutter points in 3 scans inside one tentative gate (a few km^2
  out of ~7e4 km^2, with the range-rate gate on top): we allow at most 0.05 per scan;
* targets are > 10 km apart, so each truth must keep one track id (no swaps).
"""

import numpy as np

import tracking

SIG_R, SIG_AZ, SIG_RR = 20.0, 2e-3, 1.0


def test_multi_target_scene_completeness_false_tracks_and_ids():
    rng = np.random.default_rng(42)
    n, dt, n_scans = 8, 2.0, 40
    ang = np.linspace(-np.pi, np.pi, n, endpoint=False)
    rad = np.linspace(40e3, 120e3, n)
    pos = np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)
    h = rng.uniform(-np.pi, np.pi, n)
    vel = rng.uniform(80, 250, n)[:, None] * np.stack([np.cos(h), np.sin(h)], 1)
    tr = tracking.Tracker(motion=tracking.ConstantVelocity(accel_std_mps2=1.0))
    truths, ests, ids = [], [], {k: set() for k in range(n)}
    for s in range(n_scans):
        t = dt * (s + 1)
        p = pos + vel * t
        meas = []
        for k in np.flatnonzero(rng.random(n) < 0.9):
            r = np.hypot(*p[k])
            meas.append(
                tracking.Measurement(
                    range_m=r + SIG_R * rng.standard_normal(),
                    azimuth_rad=np.arctan2(p[k, 1], p[k, 0]) + SIG_AZ * rng.standard_normal(),
                    range_rate_mps=p[k] @ vel[k] / r + SIG_RR * rng.standard_normal(),
                    time_s=t,
                    sigma_range_m=SIG_R,
                    sigma_azimuth_rad=SIG_AZ,
                    sigma_range_rate_mps=SIG_RR,
                )
            )
        for _ in range(rng.poisson(5)):
            meas.append(
                tracking.Measurement(
                    range_m=np.sqrt(rng.uniform(20e3**2, 150e3**2)),
                    azimuth_rad=rng.uniform(-np.pi, np.pi),
                    range_rate_mps=rng.uniform(-300, 300),
                    time_s=t,
                    sigma_range_m=SIG_R,
                    sigma_azimuth_rad=SIG_AZ,
                    sigma_range_rate_mps=SIG_RR,
                )
            )
        meas = [meas[i] for i in rng.permutation(len(meas))]
        out = [x for x in tr.step(meas, t) if x.status == "confirmed"]
        if s >= 5:  # after the 2-of-3 confirmation delay
            est = np.array([x.position_m for x in out]).reshape(-1, 2)
            truths.append(p)
            ests.append(est)
            for k in range(n):
                d = np.hypot(*(est - p[k]).T) if len(est) else np.array([])
                if len(d) and d.min() < 1000.0:
                    ids[k].add(out[int(np.argmin(d))].track_id)
    q = tracking.track_quality(truths, ests, threshold_m=1000.0)
    assert q.completeness >= 0.95, q
    assert q.false_track_rate <= 0.05, q
    assert all(len(v) == 1 for v in ids.values()), ids
    # GOSPA's missed/false counts agree with the track-quality counts at c = threshold
    dec = [
        tracking.gospa_decomposition(X, Y, 1000.0, 2.0) for X, Y in zip(truths, ests, strict=True)
    ]
    assert sum(d.n_assigned for d in dec) == q.n_covered
    assert sum(d.n_false for d in dec) == q.n_false
