"""The STAP plots of a ring (sim.analysis.stap, stap_plots; `mfrsim stap`), checked against
closed forms and laws that do not come from the code under test:

* the optimal loss is (1/NM) sum_i |u_i^H v|^2 / lambda_i on R_u's eigenbasis (a second
  algorithm), exactly 1 without clutter and jammers, and 0 <= 1 - L <= v^H R_c v / NM with
  clutter (so L -> 0 dB wherever the clutter's periodogram at the look is small);
* SMI's loss over the optimal is Beta(K - NM + 2, NM - 1) at every Doppler (Reed, Mallett
  & Brennan 1974): the Monte Carlo mean sits within its CLT band of (K + 2 - NM)/(K + 1);
* no adaptive weight beats the optimal one (Cauchy-Schwarz);
* the notch sits at the look's clutter Doppler, beta * vartheta_L for a side-looking array;
* the files exist, are non-trivial and pass the plot checker; bad flags exit 2 by name.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import physical
from sim import load_scenario
from sim.analysis import stap
from sim.analysis.stap_plots import STAP_FILES, write_stap
from sim.cli.main import main
from sim.plotting import DPI
from tests.sim.test_plots import problems, saved_figures

SMALL = "scenarios/test-small.toml"
#: NM = 4 x 8 = 32, K = 64: every check in well under a second
MICRO = [
    "radar.array.n_elements=4",
    "radar.modes.fine_scan.n_pulses=8",
    "radar.modes.fine_track.n_pulses=8",
    "radar.processing.training_cells=64",
]
QUIET = [*MICRO, "environment.clutter.n_ambiguities=0"]


def _scn(*extra):
    return load_scenario(SMALL, overrides=[*MICRO, *extra])


@pytest.fixture(scope="module")
def view():
    return stap.stap_view(_scn(), range_m=30e3, look_deg=-20.0)


@pytest.fixture(scope="module")
def curves(view):
    return stap.sinr_loss_curves(view, rng=np.random.default_rng(5), n_doppler=41, n_draws=400)


def _steering(view, doppler):
    sc = view.scene
    return physical.steering_vector(
        view.look_spatial_freq, doppler, n_elements=sc.n_elements, n_pulses=sc.n_pulses
    )


def test_optimal_loss_is_the_eigen_sum(view, curves):
    lam, U = np.linalg.eigh(view.entry.covariance)
    V = _steering(view, curves.doppler)
    ref = np.sum(np.abs(V.conj() @ U) ** 2 / lam, axis=1) / view.n
    np.testing.assert_allclose(curves.optimal, ref, rtol=1e-10)


def test_no_clutter_no_jammer_loses_nothing():
    v = stap.stap_view(_scn("environment.clutter.enabled=false"), jammers=False)
    c = stap.sinr_loss_curves(v, rng=np.random.default_rng(0), n_doppler=11, n_draws=2)
    np.testing.assert_allclose(c.optimal, 1.0, rtol=1e-12)


def test_jammer_only_loss_is_flat_in_doppler_sherman_morrison():
    # R = I + xi I_M kron a_j a_j^H: v^H R^-1 v = M (N - xi |a_j^H a_L|^2 / (1 + N xi))
    v = stap.stap_view(_scn("environment.clutter.enabled=false"), look_deg=5.0)
    c = stap.sinr_loss_curves(v, rng=np.random.default_rng(0), n_doppler=21, n_draws=2)
    N = v.scene.n_elements
    xi = 10 ** (v.jammers[0][1] / 10)
    a_j = physical.steering_vector(stap.jammer_spatial_freqs(v)[0], 0.0, n_elements=N, n_pulses=1)
    a_l = physical.steering_vector(v.look_spatial_freq, 0.0, n_elements=N, n_pulses=1)
    ref = 1 - xi * abs(np.vdot(a_j, a_l)) ** 2 / (N * (1 + N * xi))
    np.testing.assert_allclose(c.optimal, ref, rtol=1e-10)
    assert 10 * np.log10(ref) < -1.0  # the jammer at 12 deg is near this look: a real loss


@pytest.mark.parametrize("size", [MICRO, []], ids=["NM=32", "NM=128"])
def test_optimal_loss_tends_to_zero_db_away_from_the_notch(size):
    # 1 - L = (1/NM) sum_i (1 - 1/lambda_i) |u_i^H v|^2 <= the energy fraction of v in the
    # interference subspace: small on noise-dominated Dopplers, and smaller for a larger NM
    # (the clutter rank N + beta (M - 1) grows slower than NM)
    over = [*size, "environment.clutter.n_ambiguities=0"]
    v = stap.stap_view(
        load_scenario(SMALL, overrides=over), range_m=30e3, look_deg=-20.0, jammers=False
    )
    c = stap.sinr_loss_curves(v, rng=np.random.default_rng(0), n_doppler=101, n_draws=2)
    lam, U = np.linalg.eigh(v.entry.covariance)
    f = np.sum(np.abs(_steering(v, c.doppler).conj() @ U[:, lam > 1]) ** 2, axis=1) / v.n
    assert np.all(1 - c.optimal <= f * (1 + 1e-9))
    far = np.abs(stap.wrap(c.doppler - v.clutter_doppler)) > 0.3
    worst_far_db = 10 * np.log10(c.optimal[far].min())
    assert worst_far_db > (-0.75 if v.n == 32 else -0.3)
    assert 10 * np.log10(c.optimal.min()) < -15.0  # while the notch is deep


def test_no_adaptive_weight_beats_the_optimal(curves):
    for draws in (curves.smi, curves.low_rank):
        assert np.all(draws <= curves.optimal * (1 + 1e-9))
    assert np.all(curves.clairvoyant_low_rank <= curves.optimal * (1 + 1e-9))


def test_smi_monte_carlo_mean_is_rmb_within_its_clt_band(view, curves):
    n, K = view.n, view.K
    a, b = K - n + 2, n - 1  # the RMB Beta law of rho_SMI / rho_opt
    sd = math.sqrt(a * b / ((a + b) ** 2 * (a + b + 1)))
    assert curves.rmb == pytest.approx(a / (a + b)) == pytest.approx((K + 2 - n) / (K + 1))
    ratio = curves.smi / curves.optimal  # (draws, D)
    D = ratio.shape[0]
    for j in (0, 10, 20, 30, 40):  # five Dopplers: z = 3.5 keeps the family's error < 0.3 %
        assert abs(ratio[:, j].mean() - curves.rmb) < 3.5 * sd / math.sqrt(D), j
    # and the spread is the law's (its variance estimate within 25 % at 400 draws)
    assert ratio[:, 20].std(ddof=1) == pytest.approx(sd, rel=0.25)


def test_low_rank_uses_the_scenario_rank_rule(view, curves):
    assert view.rank == "auto"
    assert curves.low_rank_ranks.min() >= 1
    fixed = stap.stap_view(
        _scn("radar.processing.rank=fixed", "radar.processing.fixed_rank=5"),
        range_m=30e3,
        look_deg=-20.0,
    )
    c = stap.sinr_loss_curves(fixed, rng=np.random.default_rng(1), n_doppler=5, n_draws=3)
    assert fixed.rank == 5 and set(c.low_rank_ranks) == {5} and c.clairvoyant_rank == 5


@pytest.mark.parametrize("look", [-35.0, 0.0, 25.0])
def test_notch_at_the_look_clutter_doppler(look):
    v = stap.stap_view(
        load_scenario(SMALL, overrides=QUIET), range_m=30e3, look_deg=look, jammers=False
    )
    sc = v.scene
    assert sc.platform.crab_deg == 0
    assert v.clutter_doppler == pytest.approx(float(stap.wrap(sc.beta * v.look_spatial_freq)))
    c = stap.sinr_loss_curves(v, rng=np.random.default_rng(0), n_doppler=401, n_draws=2)
    notch = c.doppler[np.argmin(c.optimal)]
    gap = abs(float(stap.wrap(notch - v.clutter_doppler)))
    assert gap <= 0.5 * (c.doppler[1] - c.doppler[0]) + 1e-9
    assert 10 * np.log10(c.optimal.min()) < -15.0


def test_jammer_in_the_spectrum_and_the_view():
    v = stap.stap_view(_scn(), range_m=30e3, look_deg=-20.0)
    assert [a for a, _ in v.jammers] == [pytest.approx(12.1, abs=0.05)]
    ring = stap.ring_spectrum(v, n_grid=21)
    tj = stap.jammer_spatial_freqs(v)[0]
    j = int(np.flatnonzero(ring.spectrum.spatial_freq == tj)[0])
    # on the jammer's own line v = b kron a_j is an eigenvector of I + R_j with eigenvalue
    # 1 + N JNR, so MVDR reads (1 + N JNR) / NM there; clutter (R_c >= 0) only adds
    jnr = 10 ** (v.jammers[0][1] / 10)
    level = ring.spectrum.power[:, j] * v.n
    assert np.all(level >= (1 + v.scene.n_elements * jnr) * (1 - 1e-9))
    quiet = stap.stap_view(_scn("environment.clutter.enabled=false"), range_m=30e3)
    flat = stap.ring_spectrum(quiet, n_grid=21).spectrum
    jq = int(np.flatnonzero(flat.spatial_freq == tj)[0])
    np.testing.assert_allclose(flat.power[:, jq] * v.n, 1 + v.scene.n_elements * jnr, rtol=1e-9)
    assert ring.spectrum.power.shape == (21, 22)


def test_write_stap_files_pass_the_plot_checker(tmp_path):
    with saved_figures() as figs:
        files = write_stap(_scn(), tmp_path, n_draws=10)
    assert [p.name for p in files] == list(STAP_FILES)
    assert all(p.stat().st_size > 20_000 for p in files if p.suffix == ".png")
    assert len(figs) == 2
    for fig, path, dpi in figs:
        assert problems(fig, dpi) == [], path
        assert dpi >= DPI
        assert fig.axes[0].get_legend() is not None
    info = json.loads(files[2].read_text())
    assert info["NM"] == 32 and info["K"] == 64 and info["n_draws"] == 10
    assert info["smi"]["rmb_expected_ratio"] == pytest.approx((64 + 2 - 32) / 65)


def test_cli_writes_the_plots(tmp_path, capsys):
    out = tmp_path / "stap"
    args = ["stap", SMALL, "-o", str(out), "--range-km", "30", "--look-deg", "-20", "--draws", "4"]
    assert main([*args, *(a for s in MICRO for a in ("--set", s))]) == 0
    text = capsys.readouterr().out
    assert "RMB" in text and "ring 30.01 km" in text  # the range bin nearest 30 km
    assert sorted(p.name for p in out.iterdir()) == sorted(STAP_FILES)


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--range-km", "3"], "--range-km 3"),
        (["--range-km", "nan"], "--range-km nan"),
        (["--range-km", "900"], "--range-km 900"),
        (["--look-deg", "75"], "--look-deg 75"),
        (["--look-deg", "inf"], "--look-deg inf"),
        (["--mode", "nope"], "--mode 'nope'"),
    ],
)
def test_cli_bad_input_exits_2_naming_the_flag(tmp_path, capsys, flags, named):
    assert main(["stap", SMALL, "-o", str(tmp_path / "x"), *flags]) == 2
    err = capsys.readouterr().err
    assert named in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "flags", [["--draws", "1"], ["--range-km", "abc"], ["--jammers", "x"], ["--seed", "-1"]]
)
def test_cli_unparsable_flags_exit_2(tmp_path, capsys, flags):
    with pytest.raises(SystemExit) as e:
        main(["stap", SMALL, "-o", str(tmp_path / "x"), *flags])
    assert e.value.code == 2
    assert flags[0] in capsys.readouterr().err
