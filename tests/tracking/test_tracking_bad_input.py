"""Tracker.step rejects a measurement whose unbiased converted position is not finite with a
ValueError naming it, before any track is touched (it used to crash inside cKDTree)."""

import math

import numpy as np
import pytest

from tracking import Measurement, Tracker


def _meas(t, *, r=30e3, az=0.3, s_az=1e-3):
    return Measurement(
        range_m=r,
        azimuth_rad=az,
        time_s=t,
        sigma_range_m=10.0,
        sigma_azimuth_rad=s_az,
        range_rate_mps=-50.0,
        sigma_range_rate_mps=1.0,
    )


def test_nonfinite_converted_position_raises_and_leaves_state_unchanged():
    trk = Tracker()
    trk.step([_meas(0.5)], 1.0)
    trk.step([_meas(1.5)], 2.0)
    before = [(tr.track_id, tr.status, tr.x.copy()) for tr in trk.tracks]
    assert before  # one track exists
    # finite polar inputs whose conversion underflows exp(-sigma_az^2/2) -> r / 0 = inf
    bad = _meas(2.5, s_az=40.0)
    assert math.isfinite(bad.range_m) and math.isfinite(bad.sigma_azimuth_rad)
    with pytest.raises(ValueError, match=r"measurement 1 converts to a non-finite"):
        trk.step([_meas(2.5), bad], 3.0)
    after = [(tr.track_id, tr.status, tr.x.copy()) for tr in trk.tracks]
    assert [a[:2] for a in after] == [b[:2] for b in before]
    for a, b in zip(after, before, strict=True):
        np.testing.assert_array_equal(a[2], b[2])
    assert trk.time_s == 2.0  # the step was not committed
    trk.step([_meas(2.5)], 3.0)  # and the tracker still works


def test_range_near_float_limit_raises():
    trk = Tracker()
    with pytest.raises(ValueError, match="non-finite Cartesian"):
        trk.step([_meas(0.5, r=1e308, s_az=0.5)], 1.0)
