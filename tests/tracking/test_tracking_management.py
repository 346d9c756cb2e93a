"""Track management on scripted detection sequences, and bad input leaving state untouched."""

import copy

import numpy as np
import pytest

import tracking
from tracking.filters import MeasurementArrays

V = np.array([100.0, -40.0])
P0 = np.array([20e3, 10e3])


def _det(t, pos=None, **kw):
    p = P0 + V * t if pos is None else np.asarray(pos, float)
    r = float(np.hypot(*p))
    return tracking.Measurement(
        range_m=r,
        azimuth_rad=float(np.arctan2(p[1], p[0])),
        time_s=t,
        sigma_range_m=10.0,
        sigma_azimuth_rad=1e-3,
        range_rate_mps=float(p @ V / r),
        sigma_range_rate_mps=0.5,
        **kw,
    )


def _tracker(**mg):
    return tracking.Tracker(management=tracking.TrackManagement(**mg))


def _run(tr, pattern):
    """pattern: sequence of booleans, a detection of the target at t = 1, 2, ... or none."""
    out = []
    for k, hit in enumerate(pattern):
        t = float(k + 1)
        out.append(tr.step([_det(t)] if hit else [], t))
    return out


def test_two_of_three_confirms_on_hit_miss_hit():
    tr = _tracker(confirm_m=2, confirm_n=3)
    out = _run(tr, [True, False, True])
    assert [[x.status for x in o] for o in out] == [["tentative"], ["tentative"], ["confirmed"]]
    assert out[-1][0].track_id == 1 and out[-1][0].hits == 2 and out[-1][0].opportunities == 3


def test_tentative_track_is_deleted_once_m_of_n_is_out_of_reach():
    tr = _tracker(confirm_m=2, confirm_n=3)
    out = _run(tr, [True, False])
    assert len(out[-1]) == 1  # 1 hit + 1 opportunity left can still reach 2
    assert tr.step([], 3.0) == () and tr.deleted_ids == (1,)


def test_confirmed_track_survives_two_misses_and_dies_on_the_third():
    tr = _tracker(confirm_m=2, confirm_n=3, max_misses=3)
    out = _run(tr, [True, True, False, False, True, False, False, False])
    live = [[x.track_id for x in o] for o in out]
    assert live[:7] == [[1]] * 7  # re-associated after two misses
    assert out[4][0].updated and out[4][0].consecutive_misses == 0
    assert live[7] == [] and tr.deleted_ids == (1,)


def test_unvisited_track_coasts_without_misses_and_is_reacquired():
    tr = _tracker(max_misses=2)
    _run(tr, [True, True, True])
    for t in range(4, 12):
        (trk,) = tr.step([], float(t), visited=[])
        assert trk.consecutive_misses == 0 and not trk.updated
    assert trk.last_update_s == 3.0
    # the coasting prediction is the CV extrapolation from the last update
    np.testing.assert_allclose(trk.position_m, P0 + V * 11.0, atol=5.0)
    (trk,) = tr.step([_det(12.0)], 12.0, visited=[])
    assert trk.track_id == 1 and trk.updated and trk.hits == 4


def test_visited_callable_selects_tracks_by_predicted_position():
    tr = _tracker(max_misses=1)
    far = np.array([-30e3, 5e3])
    tr.step([_det(1.0), _det(1.0, far + V)], 1.0)
    tr.step([_det(2.0), _det(2.0, far + 2 * V)], 2.0)
    # a dwell that looks only at x > 0: the far-west track coasts, the other is missed
    out = tr.step([], 3.0, visited=lambda p: p[:, 0] > 0)
    assert [x.track_id for x in out] == [2] and tr.deleted_ids == (1,)


def test_covariance_growth_deletes_a_coasting_track():
    tr = _tracker(max_position_std_m=200.0)
    _run(tr, [True, True, True])
    t, ids = 3.0, [1]
    while ids:
        t += 1.0
        out = tr.step([], t, visited=[])
        ids = [x.track_id for x in out]
        if ids:
            assert np.sqrt(np.linalg.eigvalsh(out[0].position_cov)[-1]) <= 200.0
    assert tr.deleted_ids == (1,) and t > 4.0


def test_track_ids_are_deterministic_and_in_measurement_order():
    def run():
        tr = _tracker()
        a, b = np.array([5e3, 5e3]), np.array([8e3, -2e3])
        tr.step([_det(1.0, b), _det(1.0, a)], 1.0)
        tr.step([_det(2.0, a + V), _det(2.0, b + V), _det(2.0, [3e3, 3e3])], 2.0)
        return [(x.track_id, x.status, tuple(np.round(x.position_m, 6))) for x in tr.tracks]

    first = run()
    assert [i for i, *_ in first] == [1, 2, 3] and first == run()


# --------------------------------------------------------------------------- bad input


def _state(tr):
    return (
        tr.time_s,
        tr._next_id,
        tr.deleted_ids,
        [
            (k, r.x.copy(), r.P.copy(), r.hits, r.opportunities, r.status)
            for k, r in tr._records.items()
        ],
    )


def _same(a, b):
    assert a[:3] == b[:3] and len(a[3]) == len(b[3])
    for (k1, x1, P1, *o1), (k2, x2, P2, *o2) in zip(a[3], b[3], strict=True):
        assert k1 == k2 and o1 == o2
        np.testing.assert_array_equal(x1, x2)
        np.testing.assert_array_equal(P1, P2)


def _forced(m, **fields):
    m = copy.copy(m)
    for k, v in fields.items():
        object.__setattr__(m, k, v)
    return m


@pytest.mark.parametrize(
    "make, t, exc, match",
    [
        (lambda: [_det(4.0)], 3.0, ValueError, "dt must be > 0"),  # t == previous
        (lambda: [_det(4.0)], 2.0, ValueError, "dt must be > 0"),  # t < previous
        (lambda: [_det(5.0)], 4.0, ValueError, "outside"),  # meas after t
        (lambda: [_det(3.0)], 4.0, ValueError, "outside"),  # meas before window
        (
            lambda: [_det(4.0), _forced(_det(4.0), range_m=float("nan"))],
            4.0,
            ValueError,
            "measurement 1",
        ),
        (
            lambda: [_forced(_det(4.0), covariance=np.diag([1.0, -1e-6, 1.0]))],
            4.0,
            ValueError,
            "positive definite",
        ),
        (lambda: [_det(4.0)], float("nan"), ValueError, "finite"),
        (lambda: ["not a measurement"], 4.0, TypeError, "tracking.Measurement"),
    ],
)
def test_bad_input_raises_and_leaves_the_tracker_untouched(make, t, exc, match):
    tr = _tracker()
    _run(tr, [True, True, True])
    before = _state(tr)
    with pytest.raises(exc, match=match):
        tr.step(make(), t)
    _same(_state(tr), before)
    tr.step([_det(4.0)], 4.0)  # and it carries on normally
    assert tr.tracks[0].hits == 4


def test_bad_visited_raises_and_leaves_the_tracker_untouched():
    tr = _tracker()
    _run(tr, [True, True])
    before = _state(tr)
    with pytest.raises(ValueError, match="unknown track ids"):
        tr.step([_det(3.0)], 3.0, visited=[1, 99])
    with pytest.raises(ValueError, match="bool array"):
        tr.step([_det(3.0)], 3.0, visited=lambda p: np.ones(5))
    _same(_state(tr), before)


def _plain(t, pos):
    """A detection without range-rate (the velocity of a new track is all prior)."""
    p = np.asarray(pos, float)
    return tracking.Measurement(
        range_m=float(np.hypot(*p)),
        azimuth_rad=float(np.arctan2(p[1], p[0])),
        time_s=t,
        sigma_range_m=10.0,
        sigma_azimuth_rad=1e-3,
    )


@pytest.mark.parametrize("max_speed, associated", [(np.inf, True), (1000.0, True), (300.0, False)])
def test_speed_gate_keeps_a_single_hit_track_off_an_unreachable_detection(max_speed, associated):
    # second detection 700 m cross-range from the first, 1 s later: inside the chi^2 gate of
    # the 300 m/s velocity prior, but out of reach of a 300 m/s target
    u = P0 / np.hypot(*P0)
    p2 = P0 + 700.0 * np.array([-u[1], u[0]])
    tr = tracking.Tracker(
        initiator=tracking.MeasurementInitiator(max_speed_mps=max_speed),
        management=tracking.TrackManagement(confirm_m=2, confirm_n=3),
    )
    tr.step([_plain(1.0, P0)], 1.0)
    out = tr.step([_plain(2.0, p2)], 2.0)
    if associated:
        assert [(x.track_id, x.hits, x.status) for x in out] == [(1, 2, "confirmed")]
    else:
        assert [(x.track_id, x.hits) for x in out] == [(1, 1), (2, 1)]


def test_speed_gate_boundary_is_v_max_dt_plus_both_position_errors():
    from tracking.gating import Gated, speed_gate

    m = tracking.ConstantVelocity()
    ma = MeasurementArrays.from_measurements([_plain(3.0, P0 + [0.0, d]) for d in (0.0, 0.0)])
    zc, Rc = ma.cartesian()
    X0 = np.zeros((2, 4))
    P0c = np.tile(np.diag([400.0, 1e4, 900.0, 1e4]), (2, 1, 1))
    gamma = 13.8
    reach = 100.0 * 2.0 + np.sqrt(gamma * (900.0 + np.linalg.eigvalsh(Rc[0])[-1]))
    d = np.linalg.norm(zc[0])
    # track 0 starts just close enough (at distance reach - 1 m), track 1 just too far
    for k, dist in enumerate((reach - 1.0, reach + 1.0)):
        X0[k, [0, 2]] = zc[0] * (1.0 - dist / d)
    g = Gated(np.array([0, 1]), np.array([0, 1]), np.array([1.0, 1.0]), np.array([2, 2]))
    single = np.array([True, True])
    out = speed_gate(g, single, X0, P0c, np.array([1.0, 1.0]), ma, m, 100.0, gamma)
    assert out.track.tolist() == [0]
    # a track with more than its initiating hit is never speed-gated
    out = speed_gate(g, np.array([True, False]), X0, P0c, np.array([1.0, 1.0]), ma, m, 100.0, gamma)
    assert out.track.tolist() == [0, 1]


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match="max_speed_mps"):
        tracking.MeasurementInitiator(max_speed_mps=0.0)
    with pytest.raises(ValueError, match="confirm_m <= confirm_n"):
        tracking.TrackManagement(confirm_m=4, confirm_n=3)
    with pytest.raises(ValueError, match="accel_std_mps2"):
        tracking.ConstantVelocity(accel_std_mps2=float("nan"))
    with pytest.raises(ValueError, match="range_rate"):
        tracking.ConvertedKF(range_rate="update")
    with pytest.raises(ValueError, match="positive definite"):
        tracking.nees(np.zeros(2), np.zeros(2), np.array([[1.0, 0.0], [0.0, -1.0]]))
