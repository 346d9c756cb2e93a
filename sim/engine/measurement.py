"""From a dwell's outcome to what the radar reports: the logged :class:`Detection` and the
tracker's :class:`tracking.Measurement`, for a detected target (:func:`measure_target`,
accuracy from the CPI's SNR) and for a noise crossing (:func:`false_alarm`). Used by the
epoch's dwells (:class:`sim.engine.epoch.EpochRunner`); the draws from ``rng`` are in a
fixed order, part of the run's reproducibility.
"""

from __future__ import annotations

import math

import numpy as np

import physical
import tracking
from sim.engine.dwell import DwellPhysics
from sim.engine.epoch_types import Detection
from sim.engine.targets import TargetGeometry, TargetReturn


def db(x: float) -> float:
    """10 log10(x) in dB, floored at -300 dB (x <= 1e-30)."""
    return 10.0 * math.log10(max(x, 1e-30))


def sensor(state) -> tuple[tuple[float, float], tuple[float, float]]:
    """The platform's ground-plane position and velocity, as the 2-D tracker takes them."""
    p, v = state.platform_pos_m, state.platform_vel_mps
    return (float(p[0]), float(p[1])), (float(v[0]), float(v[1]))


def measure_target(
    physics: DwellPhysics,
    geom: TargetGeometry,
    ret: TargetReturn,
    mode: int,
    look: float,
    d_idx: int,
    t: float,
    state,
    background: bool,
    rng: np.random.Generator,
) -> tuple[Detection, tracking.Measurement]:
    """Measurement of a detected target. Its accuracy follows the SNR of this CPI's echo
    (rho g), never below the detection threshold's -ln(Pfa) - 1: a crossing is measured
    at least that well (the radar estimates accuracy from the measured SNR)."""
    radar = physics.radar
    k, target_id = ret.index, ret.target_id
    acc = max(ret.sinr_cpi, -math.log(radar.pfa) - 1.0)
    bw = physics.beamwidth_rad(mode, look)
    cpi = physics.modes[mode].n_pulses / radar.prf_hz
    s_r = tracking.range_sigma_m(bandwidth_hz=radar.bandwidth_hz, sinr_linear=acc)
    s_a = tracking.azimuth_sigma_rad(beamwidth_rad=bw, sinr_linear=acc)
    s_v = tracking.range_rate_sigma_mps(wavelength_m=radar.wavelength_m, cpi_s=cpi, sinr_linear=acc)
    # the tracker is 2-D: the measured range is the ground range (the altitude is known
    # to the radar from its elevation beam; DESIGN §4 tracks in the plane)
    ground = math.sqrt(
        max(
            geom.range_m[k] ** 2 - (state.target_pos_m[k, 2] - state.platform_pos_m[2]) ** 2,
            1.0,
        )
    )
    r_m = ground + s_r * rng.standard_normal()
    az = float(geom.global_azimuth_rad[k]) + s_a * rng.standard_normal()
    # ground-plane range-rate (targets and platform fly level): d|r_g|/dt = rdot R / r_g
    rdot = float(geom.range_rate_mps[k] * geom.range_m[k] / ground) + s_v * rng.standard_normal()
    mz = _measurement(radar, state, max(r_m, 1.0), az, rdot, t, acc, bw, cpi)
    return Detection(d_idx, target_id, r_m, az, rdot, db(ret.sinr), background), mz


def false_alarm(
    physics: DwellPhysics,
    fa_range_m: tuple[float, float],
    mode: int,
    look: float,
    window: tuple[float, float] | None,
    d_idx: int,
    t: float,
    state,
    background: bool,
    rng: np.random.Generator,
) -> tuple[Detection, tracking.Measurement]:
    """A noise crossing: uniform range in the processed window (``fa_range_m``, the slant
    ranges of the surveillance area, when the dwell processes all range bins), uniform
    angle in the transmit main lobe, output SNR -ln(Pfa) + Exp(1) - 1 (exponential tail)."""
    radar = physics.radar
    lo, hi = window if window is not None else fa_range_m
    r_m = rng.uniform(lo, hi)
    d = radar.spacing_wavelengths
    scene = physics.scenes[mode]
    u_look = float(physical.look_spatial_frequency(scene, r_m, math.degrees(look)))
    u = u_look + rng.uniform(-1.0, 1.0) * physical.main_lobe_halfwidth(scene)
    az_arr = math.asin(max(-1.0, min(1.0, u / d)))
    az = math.pi / 2 - az_arr  # array -> global frame
    sinr = max(-math.log(radar.pfa) + rng.exponential() - 1.0, 1.0)
    bw = physics.beamwidth_rad(mode, look)
    cpi = physics.modes[mode].n_pulses / radar.prf_hz
    rdot = rng.uniform(-0.25, 0.25) * radar.wavelength_m * radar.prf_hz
    mz = _measurement(radar, state, r_m, az, rdot, t, sinr, bw, cpi)
    return Detection(d_idx, -1, r_m, az, rdot, db(sinr), background), mz


def _measurement(radar, state, r_m, az, rdot, t, sinr, bw, cpi) -> tracking.Measurement:
    """The tracker's measurement of a detection (accuracies from its SINR, beamwidth and
    CPI; the platform as the sensor)."""
    pos, vel = sensor(state)
    return tracking.measurement_from_detection(
        range_m=r_m,
        azimuth_rad=az,
        time_s=t,
        sinr_linear=sinr,
        bandwidth_hz=radar.bandwidth_hz,
        beamwidth_rad=bw,
        wavelength_m=radar.wavelength_m,
        cpi_s=cpi,
        range_rate_mps=rdot,
        sensor_position_m=pos,
        sensor_velocity_mps=vel,
    )
