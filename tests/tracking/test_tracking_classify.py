"""Bayesian classification by RCS and speed."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.stats import norm

import tracking


@pytest.mark.parametrize("model", ["swerling1", "swerling3", "lognormal"])
def test_rcs_densities_are_normalised_with_the_stated_mean_or_median(model):
    c = tracking.TargetClass(
        "x", rcs_m2=2.0, speed_min_mps=0, speed_max_mps=1, rcs_model=model, rcs_log_std_db=4.0
    )
    pdf = lambda s: math.exp(float(c.rcs_log_likelihood(s)))  # noqa: E731
    total = quad(pdf, 0, np.inf, limit=200)[0]
    assert total == pytest.approx(1.0, abs=1e-7)
    if model == "lognormal":
        assert quad(pdf, 0, 2.0, limit=200)[0] == pytest.approx(0.5, abs=1e-7)  # median
    else:
        assert quad(lambda s: s * pdf(s), 0, np.inf, limit=200)[0] == pytest.approx(2.0, rel=1e-7)


@pytest.mark.parametrize("s_hat, sd", [(30.0, 5.0), (0.0, 2.0), (500.0, 3.0), (-4.0, 1.0)])
def test_speed_likelihood_equals_the_convolution_integral(s_hat, sd):
    c = tracking.TargetClass("x", rcs_m2=1.0, speed_min_mps=10.0, speed_max_mps=60.0)
    lo, hi = max(10.0, s_hat - 40 * sd), min(60.0, s_hat + 40 * sd)  # beyond: < 1e-340
    ref = quad(lambda v: norm.pdf(s_hat, v, sd) / 50.0, lo, hi, epsabs=0, epsrel=1e-12)[0]
    got = math.exp(c.speed_log_likelihood(s_hat, sd))
    assert got == pytest.approx(ref, rel=1e-6, abs=1e-300)


def _fly(speed, rcs_mean, rng, steps=25):
    """A target on a straight line with Swerling I RCS looks; returns tracks and looks."""
    clf = tracking.BayesClassifier()
    tr = tracking.Tracker(classifier=clf, motion=tracking.ConstantVelocity(accel_std_mps2=1.0))
    heading = rng.uniform(0, 2 * np.pi)
    v = speed * np.array([np.cos(heading), np.sin(heading)])
    p0 = np.array([30e3, 12e3])
    looks = []
    for k in range(steps):
        t = float(k + 1)
        p = p0 + v * t
        r = float(np.hypot(*p))
        rcs = rng.exponential(rcs_mean)
        looks.append(rcs)
        m = tracking.measurement_from_detection(
            range_m=r + 5 * rng.standard_normal(),
            azimuth_rad=float(np.arctan2(p[1], p[0])) + 1e-3 * rng.standard_normal(),
            range_rate_mps=float(p @ v / r) + 0.3 * rng.standard_normal(),
            time_s=t,
            sinr_linear=10**2.0,
            bandwidth_hz=1.5e6,
            beamwidth_rad=0.0141,
            wavelength_m=0.03,
            cpi_s=0.05,
            rcs_m2=rcs,
        )
        (trk,) = tr.step([m], t)
    return clf, trk, looks


@pytest.mark.parametrize("name, speed", [("aircraft", 200.0), ("uav", 25.0), ("missile", 700.0)])
def test_posterior_settles_on_the_true_class(name, speed):
    rng = np.random.default_rng(len(name) * 101 + 7)
    classes = {c.name: c for c in tracking.default_classes()}
    clf, trk, looks = _fly(speed, classes[name].rcs_m2, rng)
    assert trk.status == "confirmed" and trk.most_likely_class == name
    assert trk.class_posterior[clf.names.index(name)] > 0.99
    # the posterior is prior x prod p(rcs_k | c) x p(speed_hat | c), recomputed by hand
    v, Pv = trk.velocity_mps, trk.P[np.ix_([1, 3], [1, 3])]
    s = np.hypot(*v)
    sd = math.sqrt(v @ Pv @ v / s**2)
    logp = []
    for c in clf.classes:
        lp = -(c.rcs_m2**-1) * sum(looks) - len(looks) * math.log(c.rcs_m2)  # Swerling I
        a, b = (c.speed_min_mps - s) / sd, (c.speed_max_mps - s) / sd
        lp += math.log(max(norm.cdf(b) - norm.cdf(a), 1e-300) / (c.speed_max_mps - c.speed_min_mps))
        logp.append(lp)
    ref = np.exp(np.array(logp) - max(logp))
    np.testing.assert_allclose(trk.class_posterior, ref / ref.sum(), rtol=1e-6, atol=1e-12)


def test_classifier_configuration_is_validated():
    with pytest.raises(ValueError, match="speed_min_mps < speed_max_mps"):
        tracking.TargetClass("a", rcs_m2=1.0, speed_min_mps=5.0, speed_max_mps=5.0)
    with pytest.raises(ValueError, match="rcs_m2"):
        tracking.TargetClass("a", rcs_m2=0.0, speed_min_mps=0.0, speed_max_mps=5.0)
    c = tracking.TargetClass("a", rcs_m2=1.0, speed_min_mps=0.0, speed_max_mps=5.0)
    with pytest.raises(ValueError, match="unique"):
        tracking.BayesClassifier(classes=(c, c))
