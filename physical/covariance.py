"""Clutter, jammer and noise covariances (Ward, MIT LL TR-1015 §2-3; DESIGN §3).

Powers are normalised to the thermal noise per element per pulse (sigma^2 = 1), so
``R_u = R_c + R_j + I``. Ordering: pulse-major, element index fastest (see
:mod:`physical.steering`).

Clutter model (Ward eq. 64 with a flat earth): ring at slant range R has depression
``theta = -asin(h/R)`` and grazing angle ``psi = asin(h/R)``; it is cut into ``n_patches``
equal azimuth patches. Patch CNR per element per pulse

    xi = P_t tau G_t(phi) g(phi) lambda^2 sigma0 dA / ((4 pi)^3 k T0 F L_s R^4),
    sigma0 = gamma sin(psi),  dA = R dphi (c / 2B) sec(psi),
    g(phi) = G_e f(phi)^2,  G_t(phi) = G_e f(phi)^2 |AF(vartheta - vartheta_L)|^2 / N,

with f the element voltage pattern (backlobe included) and AF the uniform transmit array
factor steered to the look azimuth. ``R_c = sum_k xi_k v_k v_k^H`` over the patches of the
ring and of its range-ambiguous rings ``R + k R_u``, Hadamard-multiplied by the ICM taper
``T kron 1_{NxN}``.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .config import C_MPS, K_BOLTZMANN, T0_K, ClutterConfig, Scene
from .steering import (
    clutter_doppler,
    element_errors,
    element_voltage,
    spatial_frequency,
    spatial_steering,
    temporal_steering,
)


@dataclass(frozen=True, eq=False)
class ClutterPatches:
    """The patches that make up the clutter of one range bin.

    spatial : (P, N) complex, receive spatial response ``errors * a(vartheta_p)``
    doppler : (P,) float, normalised Doppler omega_p (cycles/pulse)
    cnr : (P,) float, CNR per element per pulse (linear)
    """

    spatial: np.ndarray
    doppler: np.ndarray
    cnr: np.ndarray


def radar_constant(scene: Scene) -> float:
    """P_t tau lambda^2 G_e^2 / ((4 pi)^3 k T0 F L_s)  (W s m^2 / J = m^2, per element):
    multiply by the pattern factors, the scatterer's RCS (m^2) and R^-4 to get an SNR."""
    wf, ar = scene.waveform, scene.array
    ge = 10.0 ** (ar.element_gain_db / 10.0)
    num = wf.peak_power_w * wf.pulse_width_s * wf.wavelength_m**2 * ge**2
    den = (
        (4 * math.pi) ** 3
        * K_BOLTZMANN
        * T0_K
        * 10.0 ** ((wf.noise_figure_db + wf.system_losses_db) / 10.0)
    )
    return num / den


def look_spatial_frequency(scene: Scene, range_m, look_azimuth_deg) -> np.ndarray | float:
    """vartheta_L, the spatial frequency the transmit beam is steered to for a look azimuth
    (deg) at slant range ``range_m``: the look direction at the ground's depression there
    (the convention of the clutter and of :func:`physical.target_snr`). Broadcasts."""
    h = scene.platform.altitude_m
    elev = -np.arcsin(np.minimum(h / np.asarray(range_m, dtype=float), 1.0))
    out = spatial_frequency(scene, np.radians(look_azimuth_deg), elev)
    return float(out) if np.ndim(out) == 0 else out


def pattern_gain(
    scene: Scene, azimuth_rad: np.ndarray, spatial_freq: np.ndarray, look_spatial_freq
) -> np.ndarray:
    """f(phi)^4 |AF_Ntx(vartheta - vartheta_L)|^2 / N_tx: the two-way pattern without G_e^2
    (linear): the element pattern f on transmit and receive and the array factor of the
    N_tx-element transmit aperture (``scene.n_tx``; peak N_tx on the look). Broadcasts
    over its arguments."""
    f2, af = pattern_factors(scene, azimuth_rad, spatial_freq, look_spatial_freq)
    return f2 * f2 * af


def pattern_factors(
    scene: Scene, azimuth_rad: np.ndarray, spatial_freq: np.ndarray, look_spatial_freq
) -> tuple[np.ndarray, np.ndarray]:
    """(f(phi)^2, |AF_Ntx(vartheta - vartheta_L)|^2 / N_tx): the element power pattern and
    the normalised transmit array factor (peak N_tx on the look), the factors of
    :func:`pattern_gain` (two-way) and :func:`physical.transmit_gain` (one-way). Broadcasts."""
    n_tx = scene.n_tx
    f2 = element_voltage(scene.array, azimuth_rad) ** 2
    x = np.asarray(spatial_freq) - np.asarray(look_spatial_freq)
    af = np.abs(spatial_steering(x, n_elements=n_tx).sum(axis=-1)) ** 2 / n_tx
    return f2, af


def clutter_rings(scene: Scene, range_m: float) -> np.ndarray:
    """Slant ranges (m) of the ring at ``range_m`` and of its range-ambiguous rings that
    lie above the platform altitude and below ``max_range_m`` (default: radar horizon)."""
    cl = scene.clutter
    if cl is None:
        return np.zeros(0)
    r_max = cl.max_range_m if cl.max_range_m is not None else scene.horizon_m
    ru = scene.waveform.unambiguous_range_m
    k_max = cl.n_ambiguities if cl.n_ambiguities is not None else int((r_max - range_m) // ru)
    ranges = range_m + ru * np.arange(max(k_max, 0) + 1)
    h = scene.platform.altitude_m
    return ranges[(ranges > h) & (ranges <= r_max)]


def clutter_patches(
    scene: Scene, range_m: float, *, look_azimuth_deg: float = 0.0
) -> ClutterPatches:
    """Patches of the range bin at slant range ``range_m`` (m), all ambiguous rings included.

    look_azimuth_deg : azimuth the transmit beam is steered to (deg from broadside).
    Returns :class:`ClutterPatches` with P = n_patches x (number of visible rings).
    """
    if not (math.isfinite(range_m) and range_m > 0):
        raise ValueError(f"clutter_patches: range_m must be a finite number > 0, got {range_m!r}")
    n = scene.array.n_elements
    cl = scene.clutter
    rings = clutter_rings(scene, range_m)
    if cl is None or rings.size == 0:
        return ClutterPatches(np.zeros((0, n), complex), np.zeros(0), np.zeros(0))
    h = scene.platform.altitude_m
    phi = -math.pi + 2 * math.pi * (np.arange(cl.n_patches) + 0.5) / cl.n_patches
    dphi = 2 * math.pi / cl.n_patches
    vl = look_spatial_frequency(scene, range_m, look_azimuth_deg)
    gamma = 10.0 ** (cl.gamma_db / 10.0)
    dr = C_MPS / (2.0 * scene.waveform.bandwidth_hz)
    const = radar_constant(scene)
    psi = np.arcsin(h / rings)  # grazing angle, flat earth
    el = -psi
    phi_g, el_g = np.meshgrid(phi, el)  # (rings, patches)
    r_g = rings[:, None] * np.ones_like(phi_g)
    psi_g = -el_g
    theta_s = spatial_frequency(scene, phi_g, el_g)
    area = r_g * dphi * dr / np.cos(psi_g)
    sigma = gamma * np.sin(psi_g) * area
    cnr = const * pattern_gain(scene, phi_g, theta_s, vl) * sigma / r_g**4
    spatial = spatial_steering(theta_s.ravel(), n_elements=n) * element_errors(scene.array)
    return ClutterPatches(
        spatial=spatial, doppler=clutter_doppler(scene, phi_g, el_g).ravel(), cnr=cnr.ravel()
    )


def icm_taper(
    clutter: ClutterConfig, *, n_pulses: int, prf_hz: float, wavelength_m: float
) -> np.ndarray:
    """(M, M) float ICM temporal correlation T[m, m'] = Gamma((m - m') T_r).

    gaussian (Ward eq. 100): Gamma(tau) = exp(-8 pi^2 sigma_v^2 tau^2 / lambda^2);
    billingsley (exponential velocity spectrum (b/2) exp(-b|v|) plus a DC line, ratio r):
    Gamma(tau) = r/(r+1) + 1/(r+1) * b^2 / (b^2 + (4 pi tau / lambda)^2); none: all ones.
    """
    tau = np.abs(np.subtract.outer(np.arange(n_pulses), np.arange(n_pulses))) / prf_hz
    if clutter.icm == "gaussian":
        return np.exp(-8 * np.pi**2 * clutter.icm_velocity_std_mps**2 * tau**2 / wavelength_m**2)
    if clutter.icm == "billingsley":
        r, b = clutter.icm_dc_to_ac, clutter.icm_shape_per_mps
        return r / (r + 1) + 1 / (r + 1) * b**2 / (b**2 + (4 * np.pi * tau / wavelength_m) ** 2)
    return np.ones((n_pulses, n_pulses))


def clutter_covariance(
    scene: Scene, range_m: float, *, look_azimuth_deg: float = 0.0
) -> np.ndarray:
    """Clutter covariance R_c of the range bin at ``range_m`` (Ward eq. 64, ICM eq. 100).

    Returns (NM, NM) complex Hermitian PSD, pulse-major, in units of the noise power per
    element per pulse. Cost: O((NM)^2 P) with P = patches x rings (one matrix product).
    """
    n, m = scene.array.n_elements, scene.waveform.n_pulses
    p = clutter_patches(scene, range_m, look_azimuth_deg=look_azimuth_deg)
    if p.cnr.size == 0:
        return np.zeros((n * m, n * m), complex)
    b = temporal_steering(p.doppler, n_pulses=m)
    v = (b[:, :, None] * p.spatial[:, None, :]).reshape(-1, n * m) * np.sqrt(p.cnr)[:, None]
    rc = v.T @ v.conj()
    wf = scene.waveform
    taper = icm_taper(scene.clutter, n_pulses=m, prf_hz=wf.prf_hz, wavelength_m=wf.wavelength_m)
    if scene.clutter.icm != "none":
        rc = rc * np.kron(taper, np.ones((n, n)))
    return 0.5 * (rc + rc.conj().T)


def jammer_spatial(scene: Scene) -> np.ndarray:
    """(J, N) complex spatial responses ``errors * a(vartheta_j)`` of the scene's jammers."""
    n = scene.array.n_elements
    if not scene.jammers:
        return np.zeros((0, n), complex)
    az = np.deg2rad([j.azimuth_deg for j in scene.jammers])
    el = np.deg2rad([j.elevation_deg for j in scene.jammers])
    return spatial_steering(spatial_frequency(scene, az, el), n_elements=n) * element_errors(
        scene.array
    )


def jammer_covariance(scene: Scene) -> np.ndarray:
    """Barrage-jammer covariance R_j = sum_j xi_j I_M kron a_j a_j^H (Ward eq. 47).

    xi_j = 10**(jnr_db/10) per element per pulse. Returns (NM, NM) complex.
    """
    n, m = scene.array.n_elements, scene.waveform.n_pulses
    a = jammer_spatial(scene)
    jnr = np.array([10.0 ** (j.jnr_db / 10.0) for j in scene.jammers])
    spatial = (a.T * jnr) @ a.conj() if a.size else np.zeros((n, n), complex)
    return np.kron(np.eye(m), spatial)


def interference_covariance(
    scene: Scene, range_m: float, *, look_azimuth_deg: float = 0.0
) -> np.ndarray:
    """R_u = R_c + R_j + I (noise power 1): the interference-plus-noise covariance that
    every SINR, weight and "true R" uses (DESIGN §3). (NM, NM) complex."""
    nm = scene.dimension
    return (
        clutter_covariance(scene, range_m, look_azimuth_deg=look_azimuth_deg)
        + jammer_covariance(scene)
        + np.eye(nm)
    )


@dataclass(frozen=True, eq=False)
class CachedCovariance:
    """R_u of one range ring with its lower Cholesky factor (R_u = L L^H); :meth:`eigen`
    adds its eigendecomposition on first use (O((NM)^3), kept)."""

    range_m: float
    covariance: np.ndarray
    cholesky: np.ndarray

    def eigen(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eigenvalues ascending (NM,), eigenvectors U (NM, NM), U^H) of R_u, computed once."""
        eig = self.__dict__.get("_eigen")
        if eig is None:
            lam, U = np.linalg.eigh(self.covariance)
            Uh = np.ascontiguousarray(U.conj().T)
            for a in (lam, U, Uh):
                a.setflags(write=False)
            eig = (lam, U, Uh)
            object.__setattr__(self, "_eigen", eig)
        return eig


#: entries shared by every CovarianceCache of the process, keyed (scene, ring, look): R_u is
#: a function of these alone, and runs of one scene (a study's points, a test's key
#: changes) meet the same rings; LRU, bounded in bytes (an entry is R_u, its Cholesky
#: factor and, once used, U and U^H: 4 (NM)^2 complex, 1 MB at NM = 128). The bound is the
#: shared store's: each cache's own LRU (``maxsize`` entries) may still hold entries the
#: store evicted. An entry is computed at the look of the first miss; later looks that round
#: to the same key (to 1e-9 deg) share it. A lock keeps the store consistent under threads
#: (a Dask worker may run several).
SHARED_MAX_BYTES = 512 * 2**20
_shared: OrderedDict[tuple, CachedCovariance] = OrderedDict()
_shared_bytes = [0]
_shared_lock = threading.Lock()
_scene_tokens: dict[Scene, int] = {}


class CovarianceCache:
    """LRU cache of R_u keyed by range ring (bin index round(R / (c/2B))) and look azimuth.

    A miss costs one :func:`interference_covariance` (O((NM)^2 P)) and one Cholesky
    (O((NM)^3 / 3)), unless another cache of the process holds the same scene's entry
    (up to ``SHARED_MAX_BYTES`` of entries are shared: the same read-only arrays); a hit costs a
    dictionary look-up. The cached arrays are read-only. ``hits`` and ``misses`` count
    this cache's look-ups.
    """

    def __init__(self, scene: Scene, *, maxsize: int = 512) -> None:
        if not isinstance(maxsize, int) or maxsize < 1:
            raise ValueError(f"CovarianceCache: maxsize must be an int >= 1, got {maxsize!r}")
        self.scene = scene
        self.maxsize = maxsize
        self.hits = 0
        self.misses = 0
        self._store: OrderedDict[tuple[int, float], CachedCovariance] = OrderedDict()
        self._token = _scene_tokens.setdefault(scene, len(_scene_tokens))

    def ring_index(self, range_m: float) -> int:
        """Range-bin index of ``range_m`` on the grid k c/(2B)."""
        return int(round(range_m / self.scene.waveform.range_resolution_m))

    def get(self, range_m: float, *, look_azimuth_deg: float = 0.0) -> CachedCovariance:
        """R_u and its Cholesky factor for the ring nearest ``range_m``."""
        key = (self.ring_index(range_m), round(float(look_azimuth_deg), 9))
        hit = self._store.get(key)
        if hit is not None:
            self.hits += 1
            self._store.move_to_end(key)
            return hit
        self.misses += 1
        skey = (self._token, *key)
        with _shared_lock:
            entry = _shared.get(skey)
            if entry is not None:
                _shared.move_to_end(skey)
        if entry is None:
            ring_range = key[0] * self.scene.waveform.range_resolution_m
            r = interference_covariance(self.scene, ring_range, look_azimuth_deg=look_azimuth_deg)
            chol = np.linalg.cholesky(r)
            r.setflags(write=False)
            chol.setflags(write=False)
            entry = CachedCovariance(ring_range, r, chol)
            with _shared_lock:
                if skey not in _shared:
                    _shared[skey] = entry
                    _shared_bytes[0] += 4 * r.nbytes
                    while _shared_bytes[0] > SHARED_MAX_BYTES and len(_shared) > 1:
                        _shared_bytes[0] -= 4 * _shared.popitem(last=False)[1].covariance.nbytes
        self._store[key] = entry
        if len(self._store) > self.maxsize:
            self._store.popitem(last=False)
        return entry


def clear_shared_covariances() -> None:
    """Empty this process's shared covariance store (a cold start, e.g. for each repeat of a
    benchmark that compares a long-lived process with freshly started workers)."""
    with _shared_lock:
        _shared.clear()
        _shared_bytes[0] = 0
