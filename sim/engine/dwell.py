r"""One dwell of the radar on the true scene: which targets it illuminates, their adaptive
output SINR, and whether they are detected (DESIGN §2-§3).

A *dwell* is one CPI of M pulses on one look direction; a *frame* is the dwells of one
mode on one scene snapshot (:meth:`DwellPhysics.frame`). The physical layer
(:mod:`physical`) gives the interference-plus-noise covariance R_u = R_c + R_j + I of the
range ring at the target (Ward's clutter model with the transmit beam steered to the look
direction, the barrage jammers that are on, unit noise) and its Cholesky factor, cached
per (ring, look) in a :class:`physical.CovarianceCache`. For every illuminated target
(inside the transmit main lobe |vartheta - vartheta_L| < 1/N_tx and the range window):

* the echo power per element per pulse from the radar equation
  sigma_t^2 = K P_mode f(phi)^4 |AF_Ntx(vartheta - vartheta_L)|^2 / N_tx * sigma(alpha) / R^4
  (K the radar constant per watt, from :func:`physical.target_snr`; the two-way pattern of
  an N_tx-element transmit aperture and the element pattern f = |cos phi| on receive);
* the optimal SINR rho_opt = sigma_t^2 v^H R_u^{-1} v (DESIGN §3), v = b(omega) kron a(vartheta)
  at the target's true spatial frequency and Doppler (relative to the moving platform);
* the adaptive SINR of the sample-matrix-inverse weights trained on K cells, evaluated
  with the true R_u: rho = sigma_t^2 |w^H v|^2 / (w^H R_u w).

Two fidelities, both real physics:

``cheap`` (per-epoch; scenario ``run.fidelity = "fast"``)
    rho = rho_opt * L with the SMI loss L ~ Beta(K - NM + 2, NM - 1), its exact law for
    Gaussian, target-free training (Reed, Mallett & Brennan 1974;
    :func:`physical.smi_loss_draw`). Detection by the adaptive matched filter with the
    output noise power known: |sqrt(rho g) + n|^2 > -ln(Pfa), n ~ CN(0, 1), g the CPI's
    Swerling power factor (so Pd = Pfa^{1/(1+rho)} for Swerling 1).
``full`` (full-CPI; ``run.fidelity = "full_cpi"``)
    the K training snapshots and the cell under test are drawn from CN(0, R_u) through the
    cached Cholesky factor, plus the echo sqrt(sigma_t^2 g) e^{j phi} v in the cell under
    test; R_hat = S/K (:func:`physical.sample_covariance`), w = R_hat^{-1} v, rho from that
    w (:func:`physical.adaptive_sinr`), and Kelly's GLRT
    |v^H R^-1 x|^2 / ((v^H R^-1 v)(K + x^H R^-1 x)) against its closed-form threshold
    1 - Pfa^{1/(K-NM+1)} (Kelly 1986).

False alarms: a dwell tests (range cells in its window) * M range-Doppler cells; their
number is Binomial(cells, Pfa).

Approximations, stated: the ring covariance is evaluated on a grid of ranges
(``RING_SPACING_M`` of :mod:`sim.engine.radar`; the target uses its exact range), looks
are steered on a grid of 1/(4N) in spatial frequency (steering quantisation: the beam
really points there), the clutter reflectivity of a ring is that of the region under the
look direction, the clutter of a spoiled beam (N_tx < N) uses the full-aperture transmit
pattern scaled by N_tx/N (physical has no sub-aperture transmit option), and Swerling 2/4
are drawn per CPI.

The radar and its modes (:class:`RadarConfig`, :class:`ModeConfig`) are in
:mod:`sim.engine.radar`, the targets' geometry and returns (:class:`TargetGeometry`,
:class:`TargetReturn`) in :mod:`sim.engine.targets`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.linalg import solve_triangular

import physical
from physical import CovarianceCache
from physical import JammerConfig as PhysJammer
from sim.engine.radar import ModeConfig, RadarConfig
from sim.engine.scene import SceneState
from sim.engine.targets import TargetGeometry, TargetReturn

FIDELITIES = ("cheap", "full")


class DwellPhysics:
    """The physical layer as the engine uses it; one verb: :meth:`dwell`.

    Holds one :class:`physical.CovarianceCache` per (mode, clutter gamma, jammer on/off
    pattern); each caches R_u and its Cholesky factor per (ring, look).
    """

    def __init__(self, radar: RadarConfig, modes: tuple[ModeConfig, ...], environment) -> None:
        self.radar, self.modes, self.env = radar, modes, environment
        for m in modes:
            if m.tx_elements > radar.n_elements:
                raise ValueError(
                    f"ModeConfig {m.name!r}: tx_elements = {m.tx_elements} "
                    f"exceeds n_elements = {radar.n_elements}"
                )
            nm = radar.n_elements * m.n_pulses
            if radar.training_cells < nm + 1:
                raise ValueError(
                    f"radar.processing.training_cells = {radar.training_cells} < NM + 1 = "
                    f"{nm + 1} for mode {m.name!r}: the sample covariance would be singular"
                )
        self._caches: dict[tuple, CovarianceCache] = {}
        ref = radar.scene
        # radar constant P_t tau lambda^2 G_e^2 / ((4 pi)^3 k T0 F L) per watt of peak power:
        # the broadside on-beam SNR of 1 m^2 at 10 km, divided by the transmit gain N
        self._k_per_w = (
            physical.target_snr(
                ref,
                range_m=1.0e4,
                rcs_m2=1.0,
                azimuth_deg=0.0,
                look_azimuth_deg=0.0,
                elevation_deg=0.0,
            )
            * 1.0e16
            / radar.n_elements
            / ref.waveform.peak_power_w
        )
        self.cache_hits = 0
        self.cache_misses = 0

    def _cache(self, mode: int, gamma_db: float, jams: tuple) -> CovarianceCache:
        key = (mode, gamma_db, jams)
        cache = self._caches.get(key)
        if cache is None:
            m, ref = self.modes[mode], self.radar.scene
            # clutter of a spoiled beam: the full-aperture pattern scaled by N_tx / N
            power = m.peak_power_w * m.tx_elements / self.radar.n_elements
            clutter = (
                None if ref.clutter is None else dataclasses.replace(ref.clutter, gamma_db=gamma_db)
            )
            scene = dataclasses.replace(
                ref,
                waveform=dataclasses.replace(ref.waveform, n_pulses=m.n_pulses, peak_power_w=power),
                clutter=clutter,
                jammers=tuple(PhysJammer(azimuth_deg=az, jnr_db=jnr) for az, jnr in jams),
            )
            cache = CovarianceCache(scene, maxsize=max(4, self.radar.cache_size // 4))
            self._caches[key] = cache
            if len(self._caches) > 64:  # drop the oldest bank
                self._caches.pop(next(iter(self._caches)))
        return cache

    def _gamma_db(self, ring_m: float, look_rad: float) -> float:
        h = self.radar.scene.platform.altitude_m
        ground = math.sqrt(max(ring_m**2 - h**2, 0.0))
        return float(self.env.gamma_db_at(ground, math.degrees(look_rad)))

    # -------------------------------------------------------------------- beam grids
    def beam_grid(self, mode: int) -> np.ndarray:
        """Array azimuths (rad) of the ``n_beams`` scan positions of ``mode``, uniform in
        spatial frequency across the scan sector, snapped to the look grid."""
        m = self.modes[mode]
        d = self.radar.spacing_wavelengths
        lo, hi = (d * math.sin(math.radians(a)) for a in self.radar.scan_sector_deg)
        u = lo + (np.arange(m.n_beams) + 0.5) * (hi - lo) / m.n_beams
        return np.array([self.snap_look(float(math.asin(x / d))) for x in u])

    def track_cluster(self, mode: int, azimuth_rad: float) -> list[float]:
        """The ``n_beams`` looks of a track update: centred on ``azimuth_rad``, spaced half
        a transmit beamwidth (1 / (2 N_tx)) in spatial frequency, kept inside the scan
        sector (the array does not steer beyond it) and snapped to the grid."""
        m = self.modes[mode]
        d = self.radar.spacing_wavelengths
        lo, hi = (d * math.sin(math.radians(a)) for a in self.radar.scan_sector_deg)
        u0 = d * math.sin(azimuth_rad)
        offs = (np.arange(m.n_beams) - (m.n_beams - 1) / 2) / (2 * m.tx_elements)
        return [self.snap_look(math.asin(min(max(u0 + o, lo), hi) / d)) for o in offs]

    def in_sector(self, azimuth_rad: float, *, margin_rad: float = 0.0) -> bool:
        """Whether an array azimuth lies in the scan sector widened by ``margin_rad``."""
        lo, hi = (math.radians(a) for a in self.radar.scan_sector_deg)
        return lo - margin_rad <= azimuth_rad <= hi + margin_rad

    def snap_look(self, azimuth_rad: float) -> float:
        """Nearest look on the grid of step 1/(4N) in spatial frequency (cache key)."""
        d = self.radar.spacing_wavelengths
        step = 0.25 / self.radar.n_elements
        u = round(d * math.sin(azimuth_rad) / step) * step
        return float(math.asin(max(-1.0, min(1.0, u / d))))

    def beamwidth_rad(self, mode: int, look_rad: float) -> float:
        """Half-power beamwidth 0.886 lambda / (N_tx d cos(look)) of the transmit beam."""
        m = self.modes[mode]
        return 0.886 / (m.tx_elements * self.radar.spacing_wavelengths * math.cos(look_rad))

    # ------------------------------------------------------------------------- dwell
    def dwell(
        self,
        state: SceneState,
        geom: TargetGeometry,
        *,
        mode: int,
        look_rad: float,
        range_window_m: tuple[float, float] | None,
        fidelity: str,
        rng: np.random.Generator,
    ) -> tuple[list[TargetReturn], int]:
        """One CPI of ``mode`` looking at array azimuth ``look_rad`` (see :meth:`frame`).

        Returns (illuminated targets, number of false alarms)."""
        rets, n_fa = self.frame(
            state,
            geom,
            mode=mode,
            looks_rad=[look_rad],
            windows_m=[range_window_m],
            fidelity=fidelity,
            rng=rng,
        )
        return rets[0], int(n_fa[0])

    def frame(
        self,
        state: SceneState,
        geom: TargetGeometry,
        *,
        mode: int,
        looks_rad,
        windows_m,
        fidelity: str,
        rng: np.random.Generator,
    ) -> tuple[list[list[TargetReturn]], np.ndarray]:
        """The CPIs of one frame: D looks of ``mode`` on the same scene snapshot.

        looks_rad : (D,) array azimuths; windows_m : D entries, each (min, max) slant range
        processed or None for all range bins.
        Returns (per dwell the illuminated targets, (D,) numbers of false alarms). The
        targets of a dwell are those inside its transmit main lobe (|vartheta - vartheta_L|
        < 1/N_tx) and its range window.
        """
        if fidelity not in FIDELITIES:
            raise ValueError(f"fidelity = {fidelity!r} not one of {FIDELITIES}")
        r, m = self.radar, self.modes[mode]
        looks = np.asarray(looks_rad, dtype=float).reshape(-1)
        D = looks.size
        d = r.spacing_wavelengths
        du = geom.spatial_freq[None, :] - d * np.sin(looks)[:, None]  # (D, T)
        lit = np.abs(du) < 1.0 / m.tx_elements  # main lobe
        for k, w in enumerate(windows_m):
            if w is not None:
                lit[k] &= (geom.range_m >= w[0]) & (geom.range_m <= w[1])
        jams = tuple(
            (round(float(az), 1), float(jnr))
            for az, jnr, on in zip(
                state.jammer_azimuth_deg, state.jammer_jnr_db, state.jammer_on, strict=True
            )
            if on
        )
        nm = r.n_elements * m.n_pulses
        K = r.training_cells
        h = r.scene.platform.altitude_m
        dwell_idx, tgt = np.nonzero(lit)  # dwell-major
        n = dwell_idx.size
        out: list[list[TargetReturn]] = [[] for _ in range(D)]
        if n:
            rng_m = geom.range_m[tgt]
            ring = np.maximum(np.round(rng_m / r.ring_spacing_m) * r.ring_spacing_m, h * 1.05)
            # two-way pattern: N_tx-element transmit aperture, element pattern f = |cos phi|
            f = np.abs(np.cos(geom.azimuth_rad[tgt]))
            af = (
                np.abs(
                    np.exp(2j * np.pi * du[dwell_idx, tgt][:, None] * np.arange(m.tx_elements)).sum(
                        axis=1
                    )
                )
                ** 2
            )
            snr = (
                self._k_per_w
                * m.peak_power_w
                * f**4
                * af
                / m.tx_elements
                * state.target_rcs_m2[tgt]
                / rng_m**4
            )
            omega = physical.radial_velocity_to_doppler(r.scene, -geom.range_rate_mps[tgt])
            V = physical.steering_vector(
                geom.spatial_freq[tgt], omega, n_elements=r.n_elements, n_pulses=m.n_pulses
            )
            g = _fluctuation(state.target_swerling[tgt], rng)  # (n,)
            if fidelity == "cheap":
                loss = np.asarray(physical.smi_loss_draw(nm, K, rng=rng, size=n), dtype=float)
                noise = (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / math.sqrt(2)
            for q in range(n):
                look = float(looks[dwell_idx[q]])
                cache = self._cache(mode, self._gamma_db(float(ring[q]), look), jams)
                h0, m0 = cache.hits, cache.misses
                cov = cache.get(float(ring[q]), look_azimuth_deg=math.degrees(look))
                self.cache_hits += cache.hits - h0
                self.cache_misses += cache.misses - m0
                y = solve_triangular(cov.cholesky, V[q], lower=True, check_finite=False)
                sinr_opt = float(snr[q]) * float(np.real(np.vdot(y, y)))  # sigma^2 v^H R^-1 v
                if fidelity == "cheap":
                    sinr = sinr_opt * float(loss[q])  # RMB loss factor
                    # AMF, known output noise: |sqrt(rho g) + n|^2 > -ln Pfa, n ~ CN(0, 1)
                    z = math.sqrt(sinr * g[q]) + noise[q]
                    detected = abs(z) ** 2 > -math.log(r.pfa)
                else:
                    sinr, detected = _full_cpi(
                        cov.cholesky,
                        cov.covariance,
                        V[q],
                        float(snr[q]),
                        float(g[q]),
                        K,
                        r.pfa,
                        rng,
                    )
                t = int(tgt[q])
                out[int(dwell_idx[q])].append(
                    TargetReturn(
                        int(state.target_id[t]),
                        t,
                        float(snr[q]),
                        sinr_opt,
                        float(sinr),
                        bool(detected),
                        float(g[q]),
                    )
                )
        bin_m = r.scene.waveform.range_resolution_m  # c / (2B)
        cells = np.array(
            [
                r.n_range_bins if w is None else max(1, int((w[1] - w[0]) / bin_m))
                for w in windows_m
            ],
            dtype=np.int64,
        )
        n_fa = rng.binomial(cells * m.n_pulses, r.pfa)
        return out, n_fa


def _fluctuation(swerling: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Echo power factors of one CPI, mean 1, per target: Swerling 0 steady, 1/2
    exponential, 3/4 chi^2 with 4 degrees of freedom (cases 2 and 4 are drawn per CPI, not
    per pulse: a CPI-level approximation of the pulse-to-pulse cases)."""
    sw = np.asarray(swerling)
    e = rng.exponential(size=sw.shape)
    gm = rng.gamma(2.0, 0.5, size=sw.shape)
    return np.where(sw == 0, 1.0, np.where(sw <= 2, e, gm))


def _full_cpi(
    L: np.ndarray,
    R: np.ndarray,
    v: np.ndarray,
    snr: float,
    g: float,
    K: int,
    pfa: float,
    rng: np.random.Generator,
) -> tuple[float, bool]:
    """Data-level SMI + Kelly GLRT for one cell under test (module doc, ``full``)."""
    nm = v.size
    z = (rng.standard_normal((K + 1, nm)) + 1j * rng.standard_normal((K + 1, nm))) / math.sqrt(2)
    X = z @ L.T  # rows ~ CN(0, R_u)
    train, x = X[:K], X[K]
    x = x + math.sqrt(snr * g) * np.exp(2j * np.pi * rng.random()) * v  # target echo
    R_hat = physical.sample_covariance(train)  # S / K
    w = physical.smi_weights(R_hat, v)  # w = S^{-1} v (scaled)
    sinr = float(physical.adaptive_sinr(R, w, v, target_power=snr))
    # Kelly's GLRT |v^H R^-1 x|^2 / ((v^H R^-1 v)(K + x^H R^-1 x)) in R_hat = S / K, and
    # its closed-form threshold (Pfa = (1 - eta)^(K - NM + 1))
    eta = float(np.squeeze(physical.kelly_glrt(x[None, :], R_hat, v[None, :], K=K)))
    thr = physical.detection_threshold("kelly", pfa, nm, K)
    return sinr, eta > thr
