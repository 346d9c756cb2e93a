"""The targets as one dwell sees them: their geometry from the array
(:class:`TargetGeometry`, :func:`target_geometry`) and the return of an illuminated target
(:class:`TargetReturn`, produced by :meth:`sim.engine.dwell.DwellPhysics.frame`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import physical
from sim.engine.radar import RadarConfig
from sim.engine.scene import SceneState


@dataclass(frozen=True)
class TargetGeometry:
    """Per-target quantities as seen from the array (T = number of targets).

    range_m, azimuth_rad (array azimuth from broadside), elevation_rad, spatial_freq,
    doppler (cycles/pulse, unwrapped), range_rate_mps (> 0 opening), global_azimuth_rad
    (counter-clockwise from +x, the tracker's frame). All (T,).
    """

    range_m: np.ndarray
    azimuth_rad: np.ndarray
    elevation_rad: np.ndarray
    spatial_freq: np.ndarray
    range_rate_mps: np.ndarray
    global_azimuth_rad: np.ndarray


def target_geometry(state: SceneState, radar: RadarConfig) -> TargetGeometry:
    """Range, angles, spatial frequency and range-rate of every target (see class doc)."""
    rel = state.target_pos_m - state.platform_pos_m
    rng_m = np.linalg.norm(rel, axis=1)
    los = rel / rng_m[:, None]
    az = np.arctan2(rel[:, 0], rel[:, 1])  # from broadside (+y), positive to +x
    el = np.arcsin(np.clip(los[:, 2], -1.0, 1.0))
    rdot = np.sum((state.target_vel_mps - state.platform_vel_mps) * los, axis=1)
    return TargetGeometry(
        range_m=rng_m,
        azimuth_rad=az,
        elevation_rad=el,
        spatial_freq=physical.spatial_frequency(radar.scene, az, el),  # (d/lambda) los_x
        range_rate_mps=rdot,
        global_azimuth_rad=np.arctan2(rel[:, 1], rel[:, 0]),
    )


@dataclass(frozen=True)
class TargetReturn:
    """One illuminated target in one dwell (linear SINRs, SNR per element per pulse).

    sinr : adaptive output SINR with the target's mean RCS at its aspect (DESIGN §3);
    fluctuation : the CPI's echo power factor g (Swerling, mean 1), so ``sinr *
    fluctuation`` is the SINR of this CPI's echo; cpi : the full-CPI processing of the
    target's window (:class:`physical.WindowOutcome`, None in the cheap fidelity), whose
    window starts at range bin ``cpi_first_bin`` (round(R / (c / 2B))).
    """

    target_id: int
    index: int
    snr: float
    sinr_opt: float
    sinr: float
    detected: bool
    fluctuation: float = 1.0
    cpi: physical.WindowOutcome | None = None
    cpi_first_bin: int = 0

    @property
    def sinr_cpi(self) -> float:
        return self.sinr * self.fluctuation
