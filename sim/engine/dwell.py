r"""One dwell of the radar on the true scene: which targets it illuminates, their adaptive
output SINR, and whether the scenario's detector detects them (DESIGN §2-§3).

A *dwell* is one CPI of M pulses on one look direction; a *frame* is the dwells of one
mode on one scene snapshot (:meth:`DwellPhysics.frame`). All the physics is
:mod:`physical`'s; this module chooses what to call. Each mode is a
:class:`physical.Scene` with its pulses, power and transmit aperture (N_tx elements:
``Scene.tx_elements``, so a spoiled beam's target and clutter patterns are both the
N_tx-element pattern). R_u = R_c + R_j + I of the range ring at the target (Ward clutter
with the beam steered to the look, the jammers that are on, unit noise) and its Cholesky
factor are cached per (ring, look) in a :class:`physical.CovarianceCache`. A target is
illuminated when it is inside the transmit main lobe |vartheta - vartheta_L| <
:func:`physical.main_lobe_halfwidth` and the range window. For the illuminated targets
:func:`physical.target_sinr` (vectorised; one triangular solve, or for the low-rank and
loaded shortcuts one product with R_u's eigenvectors, per shared R_u) gives the
radar-equation SNR (:func:`physical.target_snr`, the two-way pattern of
:func:`physical.pattern_gain`), the optimal SINR with the processor steered to the target's
spatial frequency and Doppler (a receive beam and Doppler filter on the target: no
straddle loss), the Swerling amplitudes of this CPI (:func:`physical.swerling_amplitudes`)
and, in the cheap fidelity, the adaptive SINR.

The processor is the scenario's: ``radar.processing.adaptive`` (smi, loaded_smi,
low_rank, with ``rank``: estimated per bin, Brennan's rule or fixed) gives the weights whose
SINR |w^H s|^2 / (w^H R_u w) (mean RCS, true R_u) is the target's SINR and the MDP's state;
``radar.processing.detector`` (lr-anmf, anmf, kelly, amf) decides detection at ``pfa``.

``cheap`` (scenario ``run.fidelity = "fast"``)
    a statistical shortcut of the same processor and detector. The SINR: SMI rho_opt L,
    L ~ Beta(K - NM + 2, NM - 1) (RMB, exact); low rank: the clairvoyant eigencanceler
    on the true R_u's principal subspace times Beta(K - r + 1, r) (Haimovich's asymptotic
    law, calibrated against the data-level processor); loaded SMI: the clairvoyant loaded
    weights times the same law (approximation). Detection: the detector's statistic drawn
    from its law given this CPI's SINR (:func:`physical.detector_statistic_draw`: exact for
    Kelly, ANMF and AMF; the known-subspace law with the estimated-subspace SINR for the
    LR-ANMF) against its closed-form threshold. Kelly's loss factor and the weights' RMB
    loss are drawn independently (their weak dependence through the training data is
    neglected). A target whose training cells (the full CPI's layout: ``guard_cells`` G
    each side, then K/2 cells below and above, :func:`physical.training_window`) or own
    bin hold other targets of the same dwell is drawn by
    :func:`physical.contaminated_draws` instead (one call for the frame's such cells):
    exact for Kelly, ANMF, AMF and the SMI weights, approximate for the low-rank processor
    and the LR-ANMF (the loaded weights' SINR keeps the target-free law). On the default
    scene (a six-fighter formation, all in each other's training cells) the fraction of
    target-dwells detected, 44 epochs, cheap vs full: Kelly 0.384 / 0.374, AMF 0.389 /
    0.363, ANMF 0.383 / 0.385, LR-ANMF 0.520 / 0.535 (docs/physical.md). With a clutter
    texture
    (``environment.clutter.texture_shape`` nu) every illuminated target is drawn by
    :func:`physical.textured_draw`: its cell under test and K training cells with their
    textures (and any other target's echo), the named detector and weights on them
    (exact; O(K n^2 + n^3) per target instead of the Gaussian laws' O(n^2)).
``full`` (scenario ``run.fidelity = "full_cpi"``)
    :func:`physical.process_window`: a range window of K + 2G + 1 + 2 ``cpi_margin_bins``
    bins around each illuminated target (windows of close targets merged, so targets sit in
    each other's training cells) drawn from CN(0, R_u) of its ring with the targets'
    echoes, :func:`physical.process_cpi` with the named detector on the target's bin and
    ``cpi_margin_bins`` bins either side, the named processor's weights trained on the same
    cells. Crossings in the margin bins are false alarms. ``keep_cpi_data`` keeps each
    window's data (``last_windows``) for checks.

False alarms: a dwell tests (range cells in its window; ``n_range_bins`` B for a scan
dwell) * M range-Doppler cells; their number is Binomial(cells, Pfa) (the detectors are
CFAR at Pfa), less the cells the full CPI processed, whose crossings are counted instead.

Approximations, stated: the ring covariance is evaluated on a grid of ranges
(``RING_SPACING_M`` of :mod:`sim.engine.radar`; the target uses its exact range) and a
full-CPI window uses one ring's R_u; looks are steered on a grid of 1/(4N) in spatial
frequency (steering quantisation: the beam really points there); the clutter reflectivity
of a ring is that of the region under the look direction; Swerling 2/4 (pulse-to-pulse)
echoes are not proportional to the steering vector, so the cheap laws are approximations
for them.

The radar and its modes (:class:`RadarConfig`, :class:`ModeConfig`) are in
:mod:`sim.engine.radar`, the targets' geometry and returns (:class:`TargetGeometry`,
:class:`TargetReturn`) in :mod:`sim.engine.targets`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import physical
from physical import CovarianceCache
from physical import JammerConfig as PhysJammer
from sim.engine.cpi_pool import WindowJob, run_jobs
from sim.engine.radar import ModeConfig, RadarConfig
from sim.engine.scene import SceneState
from sim.engine.targets import TargetGeometry, TargetReturn

FIDELITIES = ("cheap", "full")
#: the cheap fidelity's shortcut of each adaptive processor (physical.target_sinr methods)
CHEAP_METHOD = {"smi": "smi-beta", "low-rank": "low-rank-beta", "loaded": "loaded-beta"}


def active_jammers(state: SceneState) -> tuple[tuple[float, float], ...]:
    """(azimuth (deg, to 0.1), JNR (dB)) of the jammers that are on: the covariance-bank key."""
    return tuple(
        (round(float(az), 1), float(jnr))
        for az, jnr, on in zip(
            state.jammer_azimuth_deg, state.jammer_jnr_db, state.jammer_on, strict=True
        )
        if on
    )


class DwellPhysics:
    """The physical layer as the engine uses it; one verb: :meth:`frame`.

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
            if radar.adaptive != "low-rank" or radar.detector != "lr-anmf":
                if radar.training_cells < nm:
                    raise ValueError(
                        f"radar.processing.training_cells = {radar.training_cells} < NM = "
                        f"{nm} for mode {m.name!r}: SMI weights and the {radar.detector} "
                        f"detector need K >= NM"
                    )
        ref = radar.scene
        self.scenes = tuple(
            dataclasses.replace(
                ref,
                tx_elements=m.tx_elements,
                waveform=dataclasses.replace(
                    ref.waveform, n_pulses=m.n_pulses, peak_power_w=m.peak_power_w
                ),
            )
            for m in modes
        )
        self._caches: dict[tuple, CovarianceCache] = {}
        self._banks: list = []
        self.cache_hits = 0
        self.cache_misses = 0
        self.keep_cpi_data = False
        #: processes sharing the full CPI's windows (sim.engine.cpi_pool; run.workers)
        self.workers = 1
        self.last_windows: list[tuple[np.ndarray, list]] = []

    def rank(self, mode: int) -> int | str:
        """The low-rank processor's rank for ``mode``: "auto" (estimated per bin), Brennan's
        rule for its M, or the fixed rank."""
        r, m = self.radar, self.modes[mode]
        if r.rank_rule == "estimated":
            return "auto"
        nm = r.n_elements * m.n_pulses
        if r.rank_rule == "brennan":
            b = physical.brennan_rank(r.n_elements, m.n_pulses, self.scenes[mode].beta)
        else:
            b = r.fixed_rank
        return int(min(b, nm - 2))

    def _cache(self, mode: int, gamma_db: float, jams: tuple) -> CovarianceCache:
        key = (mode, gamma_db, jams)
        cache = self._caches.get(key)
        if cache is None:
            ref = self.scenes[mode]
            clutter = (
                None if ref.clutter is None else dataclasses.replace(ref.clutter, gamma_db=gamma_db)
            )
            scene = dataclasses.replace(
                ref,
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

    def ring_covariance(
        self, mode: int, range_m: float, look_rad: float, state: SceneState
    ) -> tuple[physical.Scene, physical.CachedCovariance]:
        """The :class:`physical.Scene` and cached R_u that a dwell of ``mode`` looking at
        array azimuth ``look_rad`` uses for the ring at slant ``range_m`` (the clutter
        reflectivity under the look, the jammers that are on in ``state``)."""
        jams = active_jammers(state)
        cache = self._cache(mode, self._gamma_db(float(range_m), float(look_rad)), jams)
        return cache.scene, cache.get(float(range_m), look_azimuth_deg=math.degrees(look_rad))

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
        half = physical.main_lobe_halfwidth(self.scenes[mode]) / 2
        offs = (np.arange(m.n_beams) - (m.n_beams - 1) / 2) * half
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
        """Half-power width of the mode's transmit beam (:func:`physical.beamwidth_rad`)."""
        return physical.beamwidth_rad(self.scenes[mode], look_rad)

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
        Returns (per dwell the illuminated targets, (D,) numbers of false alarms).
        """
        if fidelity not in FIDELITIES:
            raise ValueError(f"fidelity = {fidelity!r} not one of {FIDELITIES}")
        r, m, scene = self.radar, self.modes[mode], self.scenes[mode]
        looks = np.asarray(looks_rad, dtype=float).reshape(-1)
        D = looks.size
        look_u = physical.look_spatial_frequency(
            scene, geom.range_m[None, :], np.degrees(looks)[:, None]
        )  # (D, T)
        lit = np.abs(geom.spatial_freq[None, :] - look_u) < physical.main_lobe_halfwidth(scene)
        for k, w in enumerate(windows_m):
            if w is not None:
                lit[k] &= (geom.range_m >= w[0]) & (geom.range_m <= w[1])
        jams = active_jammers(state)
        dwell_idx, tgt = np.nonzero(lit)  # dwell-major
        out: list[list[TargetReturn]] = [[] for _ in range(D)]
        processed = np.zeros(D, dtype=np.int64)
        fa_extra = np.zeros(D, dtype=np.int64)
        if dwell_idx.size:
            entries = self._entries(mode, geom, dwell_idx, tgt, looks, jams)
            if fidelity == "cheap":
                rets = self._cheap(mode, state, geom, dwell_idx, tgt, looks, entries, rng)
            else:
                rets, processed, fa_extra = self._full(
                    mode, state, geom, dwell_idx, tgt, looks, entries, rng
                )
            for q, ret in enumerate(rets):
                out[int(dwell_idx[q])].append(ret)
        bin_m = r.scene.waveform.range_resolution_m  # c / (2B)
        cells = np.array(
            [
                r.n_range_bins if w is None else max(1, int((w[1] - w[0]) / bin_m))
                for w in windows_m
            ],
            dtype=np.int64,
        )
        tests = np.maximum(cells * m.n_pulses - processed, 0)
        n_fa = rng.binomial(tests, r.pfa) + fa_extra
        return out, n_fa

    # ----------------------------------------------------------------- the two fidelities
    def _entries(self, mode, geom, dwell_idx, tgt, looks, jams) -> list:
        """The cached R_u of each illuminated (dwell, target): its ring and look."""
        r = self.radar
        h = r.scene.platform.altitude_m
        ring = np.maximum(
            np.round(geom.range_m[tgt] / r.ring_spacing_m) * r.ring_spacing_m, h * 1.05
        )
        out = []
        self._banks = []  # the scene of each entry's cache (for the clutter split)
        for q in range(tgt.size):
            look = float(looks[dwell_idx[q]])
            cache = self._cache(mode, self._gamma_db(float(ring[q]), look), jams)
            h0, m0 = cache.hits, cache.misses
            out.append(cache.get(float(ring[q]), look_azimuth_deg=math.degrees(look)))
            self._banks.append(cache.scene)
            self.cache_hits += cache.hits - h0
            self.cache_misses += cache.misses - m0
        return out

    def _target_sinr(self, mode, state, geom, dwell_idx, tgt, looks, entries, method, rng):
        r = self.radar
        rank = self.rank(mode)
        return physical.target_sinr(
            self.scenes[mode],
            range_m=geom.range_m[tgt],
            azimuth_deg=np.degrees(geom.azimuth_rad[tgt]),
            radial_velocity_mps=-geom.range_rate_mps[tgt],
            rcs_m2=state.target_rcs_m2[tgt],
            rng=rng,
            swerling=state.target_swerling[tgt],
            look_azimuth_deg=np.degrees(looks[dwell_idx]),
            elevation_deg=np.degrees(geom.elevation_rad[tgt]),
            training_cells=r.training_cells,
            method=method,
            loading=r.loading,
            rank=None if rank == "auto" else rank,
            covariances=entries,
            matched=True,
        )

    def _bins(self, geom, tgt) -> np.ndarray:
        """Range bin (index on the grid c/(2B)) of each illuminated target."""
        return np.round(geom.range_m[tgt] / self.radar.scene.waveform.range_resolution_m).astype(
            int
        )

    def _contaminants(self, geom, dwell_idx, tgt) -> dict[int, tuple[list[int], list[int]]]:
        """q -> (the q' of the same dwell in q's training cells, those in q's own bin), for
        the q that have any: the full CPI's layout (:func:`physical.training_window`: G
        guard cells each side, K/2 training cells below and above)."""
        r = self.radar
        K, G = r.training_cells, r.guard_cells
        half = K - K // 2 + G
        offs = set(
            (physical.training_window(2 * half + 1, half, K=K, guard_cells=G) - half).tolist()
        )
        bins = self._bins(geom, tgt)
        out = {}
        for k in np.unique(dwell_idx):
            qs = np.nonzero(dwell_idx == k)[0]
            if qs.size < 2:
                continue
            for q in qs:
                d = bins[qs] - bins[q]
                tr = [int(p) for p, dd in zip(qs, d, strict=True) if p != q and int(dd) in offs]
                same = [int(p) for p, dd in zip(qs, d, strict=True) if p != q and dd == 0]
                if tr or same:
                    out[int(q)] = (tr, same)
        return out

    def _cheap(self, mode, state, geom, dwell_idx, tgt, looks, entries, rng):
        """The statistical shortcut of the named processor and detector (module doc)."""
        r, m = self.radar, self.modes[mode]
        n, K = r.n_elements * m.n_pulses, r.training_cells
        args = (mode, state, geom, dwell_idx, tgt, looks, entries)
        ts = self._target_sinr(*args, CHEAP_METHOD[r.adaptive], rng)
        g = ts.fluctuation
        sinr = np.array(ts.adaptive_sinr, dtype=float)
        if r.detector == "lr-anmf":
            lr = ts if r.adaptive == "low-rank" else self._target_sinr(*args, "low-rank-beta", rng)
            ranks = np.minimum(lr.rank, n - 2)
            stat = physical.detector_statistic_draw(
                "lr-anmf", lr.adaptive_sinr * g, n=n, K=K, rng=rng, rank=ranks
            )
        else:
            ranks = np.zeros(tgt.size, dtype=int)
            stat = physical.detector_statistic_draw(
                r.detector, ts.optimal_sinr * g, n=n, K=K, rng=rng
            )
        # targets in each other's training cells (or bin): the contaminated law
        echo = (
            ts.signal.reshape(-1, m.n_pulses, r.n_elements) * ts.amplitudes[:, :, None]
        ).reshape(tgt.size, -1)
        clutter = r.scene.clutter
        texture = None if clutter is None else clutter.texture_shape
        cont = self._contaminants(geom, dwell_idx, tgt)
        if texture is not None:  # compound-Gaussian: every target's cells with textures
            cont = {q: cont.get(q, ([], [])) for q in range(tgt.size)}
        cells = {q: (echo[q] + echo[same].sum(axis=0), echo[tr]) for q, (tr, same) in cont.items()}
        if texture is None and cells:  # one batched draw for the frame's contaminated cells
            qs = list(cells)
            d = physical.contaminated_draws(
                [entries[q] for q in qs],
                detector=r.detector,
                adaptive=None if r.adaptive == "loaded" else r.adaptive,
                steering=ts.steering[qs],
                echo=np.array([cells[q][0] for q in qs]),
                mean_signal=ts.signal[qs],
                training_echoes=[cells[q][1] for q in qs],
                K=K,
                rank=self.rank(mode),
                fluctuation=g[qs],
                rng=rng,
            )  # loaded SMI: the statistic only (no law of its weights' SINR here)
            stat[qs] = d.statistic
            if r.detector == "lr-anmf":
                ranks[qs] = d.rank
            fin = np.isfinite(d.sinr)
            sinr[np.asarray(qs)[fin]] = d.sinr[fin]
        for q, (x_q, e_q) in cells.items() if texture is not None else ():
            look = math.degrees(float(looks[dwell_idx[q]]))
            split = physical.clutter_split(entries[q], self._banks[q], look)
            d = physical.textured_draw(
                entries[q],
                split,
                detector=r.detector,
                adaptive=r.adaptive,
                loading=r.loading,
                texture_shape=texture,
                steering=ts.steering[q],
                echo=x_q,
                mean_signal=ts.signal[q],
                training_echoes=e_q,
                K=K,
                rank=self.rank(mode),
                rng=rng,
            )
            stat[q] = d.statistic
            if r.detector == "lr-anmf":
                ranks[q] = d.rank
            if math.isfinite(d.sinr):
                sinr[q] = d.sinr
        uniq, inv = np.unique(ranks, return_inverse=True)
        rk = [int(k) if r.detector == "lr-anmf" else None for k in uniq]
        thr = np.array(
            [physical.cached_detection_threshold(r.detector, r.pfa, n, K, k) for k in rk]
        )[inv]
        return [
            TargetReturn(
                int(state.target_id[t]),
                int(t),
                float(ts.snr[q]),
                float(ts.optimal_sinr[q]),
                float(sinr[q]),
                bool(stat[q] > thr[q]),
                float(g[q]),
            )
            for q, t in enumerate(tgt)
        ]

    def _full(self, mode, state, geom, dwell_idx, tgt, looks, entries, rng):
        """process_window over each dwell's merged target windows (module doc)."""
        r, m = self.radar, self.modes[mode]
        K, G, mg = r.training_cells, r.guard_cells, r.cpi_margin_bins
        ts = self._target_sinr(mode, state, geom, dwell_idx, tgt, looks, entries, "optimal", rng)
        n_el = r.n_elements
        echo = (ts.signal.reshape(-1, m.n_pulses, n_el) * ts.amplitudes[:, :, None]).reshape(
            tgt.size, -1
        )
        rank = self.rank(mode)
        bin_of = self._bins(geom, tgt)
        half = physical.window_bins(K, G, mg)
        D = looks.size
        processed = np.zeros(D, dtype=np.int64)
        fa_extra = np.zeros(D, dtype=np.int64)
        outcome: dict[int, tuple[physical.WindowOutcome, int]] = {}
        clutter = r.scene.clutter
        texture = None if clutter is None else clutter.texture_shape
        banks = self._banks
        self.last_windows = []
        # one entropy per frame from the physics stream; each window's generator spawned
        # from it by (dwell, window): the same draws whatever the number of workers
        entropy = int(rng.integers(2**63))
        jobs, placed = [], []
        for k in range(D):
            qs = sorted(np.nonzero(dwell_idx == k)[0], key=lambda q: bin_of[q])
            groups: list[list[int]] = []
            for q in qs:  # merge targets whose windows overlap
                if groups and bin_of[q] - bin_of[groups[-1][-1]] <= 2 * half:
                    groups[-1].append(q)
                else:
                    groups.append([q])
            for g, grp in enumerate(groups):
                first = int(bin_of[grp[0]]) - half
                n_bins = int(bin_of[grp[-1]]) - first + half + 1
                wts = [
                    physical.WindowTarget(
                        int(bin_of[q]) - first,
                        echo[q],
                        ts.signal[q],
                        ts.steering[q],
                        float(ts.spatial_freq[q]),
                        float(ts.doppler[q]),
                    )
                    for q in grp
                ]
                q0 = grp[0]
                kw = dict(
                    n_elements=n_el,
                    n_pulses=m.n_pulses,
                    training_cells=K,
                    guard_cells=G,
                    margin=mg,
                    detector=r.detector,
                    adaptive=r.adaptive,
                    rank=rank,
                    loading=r.loading,
                    pfa=r.pfa,
                    texture_shape=texture,
                    look_azimuth_deg=math.degrees(float(looks[dwell_idx[q0]])),
                )
                jobs.append(
                    WindowJob(
                        entries[q0],
                        n_bins,
                        wts,
                        kw,
                        (entropy, (k, g)),
                        scene=None if texture is None else banks[q0],
                        keep_data=self.keep_cpi_data,
                    )
                )
                placed.append((k, grp, first))
        for (k, grp, first), (res, data) in zip(placed, run_jobs(jobs, self.workers), strict=True):
            if self.keep_cpi_data:
                self.last_windows.append(
                    (
                        data,
                        [(int(state.target_id[tgt[q]]), o) for q, o in zip(grp, res, strict=True)],
                    )
                )
            for q, o in zip(grp, res, strict=True):
                outcome[q] = (o, first)
                processed[k] += o.bins.size
                fa_extra[k] += o.n_false_alarms
        rets = [
            TargetReturn(
                int(state.target_id[t]),
                int(t),
                float(ts.snr[q]),
                float(ts.optimal_sinr[q]),
                outcome[q][0].sinr,
                outcome[q][0].detected,
                float(ts.fluctuation[q]),
                cpi=outcome[q][0],
                cpi_first_bin=outcome[q][1],
            )
            for q, t in enumerate(tgt)
        ]
        return rets, processed, fa_extra
