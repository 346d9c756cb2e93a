r"""The STAP view of one range ring of a scenario: SINR loss against Doppler and the ring's
angle–Doppler spectrum (issue 18.4; Ward, MIT LL TR-1015, Figs. 14 and 27-30).

:func:`stap_view` takes the ring's interference-plus-noise covariance R_u from the engine's
own covariance bank (:meth:`sim.engine.dwell.DwellPhysics.ring_covariance`: the mode's
pulses, power and transmit aperture, the clutter reflectivity under the look, the
scenario's jammers), so the curves are those of the R_u the run's dwells use.

:func:`sinr_loss_curves` evaluates, on a grid of normalised Dopplers omega (cycles/pulse)
with the receive beam on the look's spatial frequency vartheta_L, the SINR loss

    L(omega) = SINR(omega) / SINR_noise-only,   SINR_noise-only = NM sigma_t^2,

(Ward eq. 95; 0 dB is a target in white noise with the matched filter) of

* the optimal processor w = R_u^{-1} v (:func:`physical.sinr_loss`);
* SMI, w = R_hat^{-1} v from K training snapshots drawn from CN(0, R_u), each weight's SINR
  on the true R_u (:func:`physical.adaptive_sinr`); Monte Carlo over ``n_draws`` seeded
  draws, with the Reed-Mallett-Brennan expectation E[L_SMI] = (K + 2 - NM)/(K + 1) L_opt
  (:func:`physical.smi_loss_mean`) as the reference;
* the low-rank eigencanceler w = (I - U_r U_r^H) v (:func:`physical.low_rank_weights`)
  with the scenario's rank rule: per draw the rank :func:`physical.estimate_rank` finds on
  R_hat ("estimated"), Brennan's rule or the fixed rank; and the clairvoyant eigencanceler
  on R_u's own principal subspace (rank :func:`physical.asymptotic_rank`);
* loaded SMI (R_hat + delta I)^{-1} v when the scenario's processor is loaded SMI.

:func:`ring_spectrum` is :func:`physical.angle_doppler_spectrum` of R_u (MVDR) with R_u's
eigenvalues (the clutter rank).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

import physical
from sim.engine.dwell import DwellPhysics
from sim.engine.engine import radar_from_scenario
from sim.engine.scene import MovingScene
from sim.engine.targets import target_geometry

#: the 10 % and 90 % quantiles of the draws drawn as each Monte Carlo curve's band
BAND = (0.1, 0.9)


@dataclass(frozen=True, eq=False)
class StapView:
    """One ring and look of a scenario, with the R_u the engine uses there.

    mode : the action whose pulses, power and aperture the dwell has; range_m : slant range
    of the ring; look_deg : array azimuth of the transmit and receive beam (from
    broadside); jammers : (azimuth deg, JNR dB) of the jammers on; scene :
    :class:`physical.Scene` of the dwell; entry : the cached R_u and its Cholesky factor;
    K : training cells; adaptive : the scenario's processor (physical's name);
    rank : the low-rank processor's rank, "auto" (estimated per draw) or an int; loading :
    the loaded processor's diagonal load; elevation_rad : the ring's depression.
    """

    scenario: str
    mode: str
    range_m: float
    look_deg: float
    jammers: tuple[tuple[float, float], ...]
    scene: physical.Scene
    entry: physical.CachedCovariance
    K: int
    adaptive: str
    rank: int | str
    loading: float
    elevation_rad: float

    @property
    def n(self) -> int:
        return self.scene.dimension

    @property
    def look_spatial_freq(self) -> float:
        return float(physical.look_spatial_frequency(self.scene, self.range_m, self.look_deg))

    @property
    def clutter_doppler(self) -> float:
        """Normalised Doppler of the ground under the look, wrapped to [-0.5, 0.5)."""
        w = physical.clutter_doppler(self.scene, math.radians(self.look_deg), self.elevation_rad)
        return float(wrap(w))


def wrap(omega):
    """Normalised Doppler folded into [-0.5, 0.5) (the PRF aliases it)."""
    return (np.asarray(omega, dtype=float) + 0.5) % 1.0 - 0.5


def default_ring(scenario) -> tuple[float, float]:
    """(slant range m, array azimuth deg) of the first target at t = 0, or of the centre of
    the surveillance region on the ground if there is no target; the azimuth clipped to the
    scan sector, the range to [1.05 h, horizon] (a ring needs ground under it)."""
    radar, _ = radar_from_scenario(scenario)
    state = MovingScene(scenario, np.random.default_rng(0)).state()  # t = 0 (only the
    # telegraph jammers draw here, their start state; the positions are the scenario's)
    lo, hi = radar.scan_sector_deg
    if state.target_pos_m.shape[0]:
        g = target_geometry(state, radar)
        r, az = float(g.range_m[0]), math.degrees(g.azimuth_rad[0])
    else:
        env, h = scenario.environment, scenario.platform.altitude_m
        x, y = float(np.mean(env.surveillance_x_m)), float(np.mean(env.surveillance_y_m))
        r, az = math.sqrt(x * x + y * y + h * h), math.degrees(math.atan2(x, y))
    r_lo, r_hi = ring_limits_m(scenario)
    return float(np.clip(r, 1.05 * r_lo, r_hi)), float(np.clip(az, lo, hi))


def ring_limits_m(scenario) -> tuple[float, float]:
    """The slant ranges a ring can have: beyond the platform's altitude (the ground) and
    inside the radar horizon (:attr:`physical.Scene.horizon_m`)."""
    radar, _ = radar_from_scenario(scenario)
    return scenario.platform.altitude_m, radar.scene.horizon_m


def stap_view(
    scenario,
    *,
    range_m: float | None = None,
    look_deg: float | None = None,
    mode: str | None = None,
    jammers: bool = True,
) -> StapView:
    """The ring at slant ``range_m`` seen by ``mode`` (default the first action) looking at
    ``look_deg``; defaults: :func:`default_ring`. ``jammers``: every jammer of the scenario
    on (the telegraph's 'on' state), else none. Raises ValueError for a range outside
    :func:`ring_limits_m`, a look outside the scan sector or an unknown mode."""
    radar, modes = radar_from_scenario(scenario)
    names = [m.name for m in modes]
    mode = names[0] if mode is None else mode
    if mode not in names:
        raise ValueError(f"mode {mode!r} is not an action of the scenario {names}")
    r0, l0 = default_ring(scenario)
    range_m = r0 if range_m is None else float(range_m)
    look_deg = l0 if look_deg is None else float(look_deg)
    lo, hi = ring_limits_m(scenario)
    if not (math.isfinite(range_m) and lo < range_m <= hi):
        raise ValueError(
            f"range {range_m:g} m: a clutter ring needs altitude {lo:g} m < range <= "
            f"horizon {hi:.0f} m"
        )
    s_lo, s_hi = radar.scan_sector_deg
    if not (math.isfinite(look_deg) and s_lo <= look_deg <= s_hi):
        raise ValueError(f"look {look_deg:g} deg is outside the scan sector [{s_lo:g}, {s_hi:g}]")
    physics = DwellPhysics(radar, modes, scenario.environment)
    state = MovingScene(scenario, np.random.default_rng(0)).state()
    state = replace(state, jammer_on=np.full(state.jammer_on.shape, bool(jammers)))
    k = names.index(mode)
    scene, entry = physics.ring_covariance(k, range_m, math.radians(look_deg), state)
    h = scene.platform.altitude_m
    return StapView(
        scenario=scenario.name,
        mode=mode,
        range_m=float(entry.range_m),
        look_deg=look_deg,
        jammers=tuple((float(j.azimuth_deg), float(j.jnr_db)) for j in scene.jammers),
        scene=scene,
        entry=entry,
        K=radar.training_cells,
        adaptive=radar.adaptive,
        rank=physics.rank(k),
        loading=radar.loading,
        elevation_rad=-math.asin(min(h / entry.range_m, 1.0)),
    )


@dataclass(frozen=True, eq=False)
class SinrLossCurves:
    """SINR losses (linear, 1 = the noise-only matched filter) on ``doppler`` (D,).

    optimal (D,); smi, low_rank, loaded : (n_draws, D) per draw, or None where the
    processor does not apply (SMI needs K >= NM; loaded only for a loaded scenario);
    low_rank_ranks (n_draws,) the rank each draw used; clairvoyant_low_rank (D,) with
    ``clairvoyant_rank``; rmb : (K + 2 - NM)/(K + 1) (None without SMI).
    """

    doppler: np.ndarray
    optimal: np.ndarray
    smi: np.ndarray | None
    low_rank: np.ndarray
    low_rank_ranks: np.ndarray
    clairvoyant_low_rank: np.ndarray
    clairvoyant_rank: int
    loaded: np.ndarray | None
    rmb: float | None


def _rank_of(view: StapView, eigenvalues: np.ndarray, *, true_covariance: bool) -> int:
    if view.rank != "auto":
        return int(view.rank)
    if true_covariance:
        return physical.asymptotic_rank(eigenvalues, view.K)
    return min(physical.estimate_rank(eigenvalues, K=view.K), view.n - 1)


def sinr_loss_curves(
    view: StapView, *, rng: np.random.Generator, n_doppler: int = 201, n_draws: int = 40
) -> SinrLossCurves:
    """The module doc's curves on ``n_doppler`` Dopplers spanning [-0.5, 0.5]; the Monte
    Carlo processors over ``n_draws`` independent sets of K training snapshots. Cost per
    draw O(K n^2 + n^3 + D n^2) (n = NM, D = n_doppler)."""
    if not (isinstance(n_doppler, int) and n_doppler >= 3):
        raise ValueError(f"sinr_loss_curves: n_doppler must be an int >= 3, got {n_doppler!r}")
    if not (isinstance(n_draws, int) and n_draws >= 2):
        raise ValueError(f"sinr_loss_curves: n_draws must be an int >= 2, got {n_draws!r}")
    sc, e, n, K = view.scene, view.entry, view.n, view.K
    om = np.linspace(-0.5, 0.5, n_doppler)
    V = physical.steering_vector(
        view.look_spatial_freq, om, n_elements=sc.n_elements, n_pulses=sc.n_pulses
    )
    R = e.covariance
    opt = physical.sinr_loss(R, V)
    lam_u, U_u, _ = e.eigen()
    r_c = _rank_of(view, lam_u, true_covariance=True)
    w_c = physical.low_rank_weights(None, V, subspace=U_u[:, n - r_c :])
    clair = physical.adaptive_sinr(R, w_c, V) / n
    use_smi = K >= n
    smi = np.empty((n_draws, n_doppler)) if use_smi else None
    loaded = np.empty((n_draws, n_doppler)) if view.adaptive == "loaded" else None
    lr = np.empty((n_draws, n_doppler))
    ranks = np.empty(n_draws, dtype=int)
    for d in range(n_draws):
        Z = physical.gaussian_snapshots(R, K, rng=rng, cholesky=e.cholesky)
        R_hat = physical.sample_covariance(Z, allow_singular=True)
        if smi is not None:
            smi[d] = physical.adaptive_sinr(R, physical.smi_weights(R_hat, V), V) / n
        if loaded is not None:
            W = physical.smi_weights(R_hat + view.loading * np.eye(n), V)
            loaded[d] = physical.adaptive_sinr(R, W, V) / n
        lam, U = np.linalg.eigh(R_hat)  # one eigh gives the rank and the subspace
        ranks[d] = _rank_of(view, lam, true_covariance=False)
        W = physical.low_rank_weights(None, V, subspace=U[:, n - ranks[d] :])
        lr[d] = physical.adaptive_sinr(R, W, V) / n
    return SinrLossCurves(
        doppler=om,
        optimal=opt,
        smi=smi,
        low_rank=lr,
        low_rank_ranks=ranks,
        clairvoyant_low_rank=clair,
        clairvoyant_rank=r_c,
        loaded=loaded,
        rmb=physical.smi_loss_mean(n, K) if use_smi else None,
    )


@dataclass(frozen=True, eq=False)
class RingSpectrum:
    """The ring's MVDR angle–Doppler spectrum and R_u's eigenvalues (descending, noise 1),
    with the ranks of Brennan's rule, the large-K estimate and the scenario's rule."""

    spectrum: physical.AngleDopplerSpectrum
    eigenvalues: np.ndarray
    brennan_rank: int
    estimated_rank: int


def ring_spectrum(view: StapView, *, n_grid: int = 101) -> RingSpectrum:
    """:func:`physical.angle_doppler_spectrum` (MVDR) of the view's R_u on an ``n_grid`` x
    ``n_grid`` grid of (vartheta, omega) over [-0.5, 0.5]^2, plus one column on each
    jammer's spatial frequency, and R_u's eigen-spectrum."""
    sc = view.scene
    kw = {"n_elements": sc.n_elements, "n_pulses": sc.n_pulses, "n_doppler": n_grid}
    R = view.entry.covariance
    parts = [physical.angle_doppler_spectrum(R, n_spatial=n_grid, method="mvdr", **kw)]
    # MVDR resolves a jammer as a line thinner than the grid: sample each jammer's own line
    for t in jammer_spatial_freqs(view):
        if abs(t) <= 0.5:
            parts.append(
                physical.angle_doppler_spectrum(
                    R, n_spatial=1, spatial_range=(t, t), method="mvdr", **kw
                )
            )
    th = np.concatenate([p.spatial_freq for p in parts])
    order = np.argsort(th, kind="stable")
    power = np.concatenate([p.power for p in parts], axis=1)[:, order]
    spec = physical.AngleDopplerSpectrum(th[order], parts[0].doppler, power, "mvdr")
    lam = view.entry.eigen()[0][::-1]
    return RingSpectrum(
        spectrum=spec,
        eigenvalues=lam,
        brennan_rank=physical.brennan_rank(sc.n_elements, sc.n_pulses, sc.beta),
        estimated_rank=physical.asymptotic_rank(lam, view.K),
    )


def clutter_ridge(view: StapView, n: int = 721) -> tuple[np.ndarray, np.ndarray]:
    """(vartheta, omega wrapped) of the ring's ground patches over azimuth -180..180 deg,
    NaN where omega wraps (so a line breaks there)."""
    az = np.radians(np.linspace(-180.0, 180.0, n))
    th = physical.spatial_frequency(view.scene, az, view.elevation_rad)
    om = physical.clutter_doppler(view.scene, az, view.elevation_rad)
    w = wrap(om)
    jump = np.abs(np.diff(w)) > 0.5
    th, w = th.astype(float), w.astype(float)
    th[1:][jump] = np.nan
    return th, w


def jammer_spatial_freqs(view: StapView) -> np.ndarray:
    """Spatial frequencies of the view's jammers at their elevations (cycles/element)."""
    sc = view.scene
    az = np.radians([j.azimuth_deg for j in sc.jammers])
    el = np.radians([j.elevation_deg for j in sc.jammers])
    return np.asarray(physical.spatial_frequency(sc, az, el), dtype=float).reshape(-1)


def summary(view: StapView, curves: SinrLossCurves, ring: RingSpectrum) -> dict:
    """The numbers behind the plots (JSON-ready; losses in dB)."""
    db = lambda x: 10.0 * np.log10(np.maximum(x, 1e-30))  # noqa: E731
    out = {
        "scenario": view.scenario,
        "mode": view.mode,
        "range_m": view.range_m,
        "look_deg": view.look_deg,
        "look_spatial_freq": view.look_spatial_freq,
        "clutter_doppler": view.clutter_doppler,
        "jammers": [{"azimuth_deg": a, "jnr_db": j} for a, j in view.jammers],
        "NM": view.n,
        "K": view.K,
        "processor": view.adaptive,
        "rank_rule": view.rank if view.rank == "auto" else int(view.rank),
        "n_draws": int(curves.low_rank.shape[0]),
        "optimal": {
            "min_loss_db": float(db(curves.optimal.min())),
            "doppler_of_min": float(curves.doppler[np.argmin(curves.optimal)]),
            "max_loss_db": float(db(curves.optimal.max())),
        },
        "low_rank": {
            "ranks": [int(r) for r in curves.low_rank_ranks],
            "clairvoyant_rank": curves.clairvoyant_rank,
            "mean_ratio_to_optimal": float(np.mean(curves.low_rank / curves.optimal)),
        },
        "spectrum": {
            "method": ring.spectrum.method,
            "peak_db_over_noise": float(np.max(ring.spectrum.power_db) + 10 * math.log10(view.n)),
            "brennan_rank": ring.brennan_rank,
            "estimated_rank": ring.estimated_rank,
            "eigenvalues_db": [float(x) for x in db(ring.eigenvalues)],
        },
    }
    if curves.smi is not None:
        ratio = curves.smi / curves.optimal
        out["smi"] = {
            "rmb_expected_ratio": curves.rmb,
            "mean_ratio": float(ratio.mean()),
            "mean_ratio_std_error": float(ratio.mean(axis=1).std(ddof=1) / math.sqrt(len(ratio))),
        }
    return out
