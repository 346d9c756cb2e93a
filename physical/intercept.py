r"""An intercept receiver (ESM / RWR) listening to the radar: the one-way radar equation,
the receiver's noise and sensitivity, per-pulse detection and pulse descriptor words
(issue 19; docs/intercept.md).

One-way radar equation (Wiley, *ELINT: The Interception and Analysis of Radar Signals*,
Artech House 2006, ch. 2; Skolnik, *Introduction to Radar Systems*, 3rd ed., eq. 12.1)

    P_r = P_t G_t(phi, vartheta) G_r lambda^2 / ((4 pi)^2 R^2 L),
    G_t = G_e f(phi)^2 |AF_Ntx(vartheta - vartheta_L)|^2 / N_tx,

with G_t the transmit gain of the dwell's beam towards the receiver: the element pattern f
(backlobe included) and the uniform N_tx-element array factor steered to the look, i.e.
the transmit half of :func:`physical.pattern_gain` (same factors, computed once in
:func:`physical.covariance.pattern_factors`): its main lobe, its sidelobes, and the
spoiled (N_tx < N) beams of the coarse modes. Noise k T0 B F; SNR = P_r / (k T0 B F).

Per pulse the receiver sees the complex envelope z = sqrt(SNR) + w, w ~ CN(0, 1) (a
non-fading pulse in receiver noise), measures the power P_m = k T0 B F |z|^2 and detects
the pulse when P_m exceeds the sensitivity S: P_d = Q_1(sqrt(2 SNR), sqrt(2 S / N))
(Marcum Q; 2 |z|^2 is non-central chi-square with 2 degrees of freedom and non-centrality
2 SNR). A detected pulse's descriptor word is measured with the standard ESM accuracy laws
(Wiley 2006, ch. 5 and 7), independent Gaussian errors with the true SNR:

* TOA (leading-edge threshold crossing, rise time t_r):  sigma_TOA = t_r / sqrt(2 SNR);
* pulse width (two independent edges):                    sigma_PW  = t_r / sqrt(SNR);
* carrier (rms frequency error of a tau-long pulse, E/N0 = SNR B tau; Skolnik eq. 6.30):
  sigma_f = sqrt(3) / (pi tau sqrt(2 SNR B tau));
* AOA (amplitude-comparison direction finding with DF beamwidth theta_B, slope k_m = 1.6):
  sigma_AOA = theta_B / (k_m sqrt(2 SNR));
* amplitude: the measured power P_m above (its noise is the envelope's);
* PRI: the difference of the measured TOAs of consecutive detected pulses of a dwell
  (NaN for the first detected pulse of a dwell), so sigma_PRI = sqrt(2) sigma_TOA.

Left out: multipath, receiver saturation, pulse-on-pulse overlap, deinterleaving of other
emitters (the radar is the only emitter), frequency agility, intrapulse modulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import C_MPS, K_BOLTZMANN, T0_K, Scene
from .covariance import pattern_factors

#: monopulse / amplitude-comparison slope of the AOA law (Skolnik eq. 9.2's k_m)
AOA_SLOPE = 1.6


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"ReceiverConfig: {name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class ReceiverConfig:
    """The intercept receiver's physics. Units in the field names.

    sensitivity_dbm : a pulse is detected when its measured power exceeds this;
    bandwidth_hz, noise_figure_db : B and F of the noise k T0 B F;
    antenna_gain_db : G_r (dBi); losses_db : L of the one-way equation (>= 0);
    rise_time_s : t_r of the TOA and PW laws; df_beamwidth_deg : theta_B of the AOA law.
    """

    sensitivity_dbm: float = -65.0
    bandwidth_hz: float = 10e6
    noise_figure_db: float = 10.0
    antenna_gain_db: float = 0.0
    losses_db: float = 3.0
    rise_time_s: float = 100e-9
    df_beamwidth_deg: float = 60.0

    def __post_init__(self) -> None:
        for name in ("bandwidth_hz", "rise_time_s", "df_beamwidth_deg"):
            _positive(name, getattr(self, name))
        for name in ("sensitivity_dbm", "noise_figure_db", "antenna_gain_db", "losses_db"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"ReceiverConfig: {name} must be a finite number, got {v!r}")
        if self.losses_db < 0:
            raise ValueError(f"ReceiverConfig: losses_db must be >= 0, got {self.losses_db!r}")

    @property
    def sensitivity_w(self) -> float:
        return 1e-3 * 10.0 ** (self.sensitivity_dbm / 10.0)


def transmit_gain(
    scene: Scene, azimuth_rad: np.ndarray, spatial_freq: np.ndarray, look_spatial_freq
) -> np.ndarray:
    """G_t = G_e f(phi)^2 |AF_Ntx(vartheta - vartheta_L)|^2 / N_tx (linear): the transmit
    gain towards (phi, vartheta) of the beam steered to vartheta_L; peak N_tx G_e on the
    look. Broadcasts over its arguments."""
    f2, af = pattern_factors(scene, azimuth_rad, spatial_freq, look_spatial_freq)
    return 10.0 ** (scene.array.element_gain_db / 10.0) * f2 * af


def intercepted_power_w(scene: Scene, receiver: ReceiverConfig, range_m, gain_t) -> np.ndarray:
    """P_r = P_t G_t G_r lambda^2 / ((4 pi)^2 R^2 L) (W) at slant range ``range_m`` (m)
    with transmit gain ``gain_t`` (linear, :func:`transmit_gain`). Broadcasts."""
    wf = scene.waveform
    gr = 10.0 ** (receiver.antenna_gain_db / 10.0)
    loss = 10.0 ** (receiver.losses_db / 10.0)
    r = np.asarray(range_m, dtype=float)
    return (
        wf.peak_power_w
        * np.asarray(gain_t)
        * gr
        * wf.wavelength_m**2
        / ((4 * math.pi) ** 2 * r**2 * loss)
    )


def receiver_noise_w(receiver: ReceiverConfig) -> float:
    """Receiver noise power k T0 B F (W) in the bandwidth B with noise figure F."""
    return K_BOLTZMANN * T0_K * receiver.bandwidth_hz * 10.0 ** (receiver.noise_figure_db / 10.0)


def descriptor_std(receiver: ReceiverConfig, snr, pulse_width_s) -> dict[str, np.ndarray]:
    """The accuracy laws of the module doc at linear SNR ``snr``: std of TOA (s), PW (s),
    carrier (Hz) and AOA (rad). Broadcasts."""
    snr = np.asarray(snr, dtype=float)
    tau = np.asarray(pulse_width_s, dtype=float)
    tr = receiver.rise_time_s
    with np.errstate(divide="ignore"):
        return {
            "toa_s": tr / np.sqrt(2.0 * snr),
            "pw_s": tr / np.sqrt(snr),
            "freq_hz": math.sqrt(3.0)
            / (math.pi * tau * np.sqrt(2.0 * snr * receiver.bandwidth_hz * tau)),
            "aoa_rad": math.radians(receiver.df_beamwidth_deg) / (AOA_SLOPE * np.sqrt(2.0 * snr)),
        }


@dataclass(frozen=True, eq=False)
class PulseDescriptors:
    """Every emitted pulse of the dwells given to :func:`intercept_pulses` (P pulses).

    dwell (P,) int, the dwell each pulse belongs to; snr (P,) true SNR (linear); detected
    (P,) bool; and the measured descriptor words (NaN where not detected): toa_s, pw_s,
    pri_s (NaN also for a dwell's first detected pulse), freq_hz, amplitude_dbm, aoa_rad.
    """

    dwell: np.ndarray
    snr: np.ndarray
    detected: np.ndarray
    toa_s: np.ndarray
    pw_s: np.ndarray
    pri_s: np.ndarray
    freq_hz: np.ndarray
    amplitude_dbm: np.ndarray
    aoa_rad: np.ndarray

    def received_per_dwell(self, n_dwells: int) -> np.ndarray:
        """(D,) number of detected pulses of each dwell."""
        return np.bincount(self.dwell[self.detected], minlength=n_dwells)


def intercept_pulses(
    receiver: ReceiverConfig,
    *,
    power_w,
    n_pulses,
    start_s,
    pri_s,
    pulse_width_s,
    carrier_hz,
    aoa_rad,
    range_m,
    rng: np.random.Generator,
) -> PulseDescriptors:
    """The receiver's view of D dwells (module doc), vectorised over all their pulses.

    power_w : (D,) received power P_r of each dwell's pulses (:func:`intercepted_power_w`);
    n_pulses : (D,) int; start_s : (D,) transmit time of each dwell's first pulse; pri_s,
    pulse_width_s, carrier_hz : (D,) or scalars; aoa_rad : (D,) true angle of arrival;
    range_m : (D,) slant range (the TOA includes the delay R / c).
    Draws per pulse: 2 normals (the envelope noise), then 4 normals per detected pulse.
    """
    n_p = np.asarray(n_pulses, dtype=np.int64).reshape(-1)
    D = n_p.size
    if np.any(n_p < 0):
        raise ValueError(f"intercept_pulses: n_pulses must be >= 0, got {n_p.tolist()}")

    def per_dwell(name, v):
        a = np.broadcast_to(np.asarray(v, dtype=float), (D,))
        if not np.all(np.isfinite(a)):
            raise ValueError(f"intercept_pulses: {name} must be finite, got {a.tolist()}")
        return a

    pw_d = per_dwell("power_w", power_w)
    pri_d, tau_d = per_dwell("pri_s", pri_s), per_dwell("pulse_width_s", pulse_width_s)
    dwell = np.repeat(np.arange(D), n_p)
    first = np.cumsum(n_p) - n_p
    idx = np.arange(dwell.size) - first[dwell]  # pulse index inside its dwell
    noise = receiver_noise_w(receiver)
    snr = pw_d[dwell] / noise
    w = (rng.standard_normal(dwell.size) + 1j * rng.standard_normal(dwell.size)) / math.sqrt(2)
    p_meas = noise * np.abs(np.sqrt(snr) + w) ** 2
    det = p_meas > receiver.sensitivity_w
    k = np.flatnonzero(det)
    sd = descriptor_std(receiver, snr[k], tau_d[dwell[k]])
    e = rng.standard_normal((4, k.size))
    nan = np.full(dwell.size, np.nan)
    toa, pw, fq, aoa, amp = nan.copy(), nan.copy(), nan.copy(), nan.copy(), nan.copy()
    t_true = (
        per_dwell("start_s", start_s)[dwell]
        + idx * pri_d[dwell]
        + per_dwell("range_m", range_m)[dwell] / C_MPS
    )
    toa[k] = t_true[k] + sd["toa_s"] * e[0]
    pw[k] = tau_d[dwell[k]] + sd["pw_s"] * e[1]
    fq[k] = per_dwell("carrier_hz", carrier_hz)[dwell[k]] + sd["freq_hz"] * e[2]
    aoa[k] = per_dwell("aoa_rad", aoa_rad)[dwell[k]] + sd["aoa_rad"] * e[3]
    amp[k] = 10.0 * np.log10(p_meas[k] / 1e-3)
    pri = nan.copy()
    if k.size > 1:
        same = dwell[k[1:]] == dwell[k[:-1]]
        pri[k[1:][same]] = np.diff(toa[k])[same]
    return PulseDescriptors(dwell, snr, det, toa, pw, pri, fq, amp, aoa)
