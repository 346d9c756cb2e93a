r"""Physical sanity measured on an engine point's own epochs (docs/studies.md, "Physical
sanity inside studies").

* SMI loss against Reed-Mallett-Brennan: for every illuminated target of every dwell the
  engine logs the optimal and the adaptive SINR (same target, same mean RCS); their ratio
  rho = SINR_SMI / SINR_opt is the SMI loss. With K i.i.d. training snapshots of dimension
  n = N M, E[rho] = (K + 2 - n) / (K + 1) (Reed, Mallett & Brennan 1974; rho ~
  Beta(K - n + 2, n - 1), :func:`physical.smi_loss_mean`). ``smi_loss_mean`` is the mean
  measured rho, ``smi_loss_rmb`` the mean of the law's prediction over the same dwells (n
  depends on the mode's pulses), ``smi_loss_gap`` their difference: its confidence interval
  over seeds should cover 0. Defined only for ``radar.processing.adaptive = "smi"``. In the
  cheap fidelity (``run.fidelity = "fast"``) the engine draws rho from that Beta law, so the
  check verifies that K, N and M reach the processor; in the full CPI it tests the
  estimated covariance itself.
* The SINR of targets inside a jammer's beam: ``jammer_beam_sinr_db`` is the mean adaptive
  SINR (dB, mean RCS) of the targets illuminated by dwells that look within half a beamwidth
  (1 / (2N) in spatial frequency) of a jammer's direction; ``jammer_beam_dwells`` counts
  them. More jammer power must never raise it (checked on paired seeds by the study report).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

import physical
from sim.engine import EpochRecord

PHYSICS_QUANTITIES = (
    "smi_loss_mean",
    "smi_loss_rmb",
    "smi_loss_gap",
    "jammer_beam_sinr_db",
    "jammer_beam_dwells",
)


def _jammer_spatial_freqs(scn) -> np.ndarray:
    """Spatial frequency d sin(az) of every jammer, at the azimuth the engine gives it
    (``sim.engine.scene``: atan2(x, y) of its position, a fixed direction)."""
    d = scn.radar.array.spacing_wavelengths
    az = [math.atan2(j.position_m[0], j.position_m[1]) for j in scn.environment.jammers]
    return d * np.sin(np.asarray(az, dtype=float))


def physics_quantities(records: Sequence[EpochRecord], scn) -> dict[str, float | None]:
    """The module doc's quantities over the epochs ``records`` of scenario ``scn``."""
    n_el = scn.radar.array.n_elements
    K = scn.radar.processing.training_cells
    smi = scn.radar.processing.adaptive == "smi"
    d = scn.radar.array.spacing_wavelengths
    half_beam = 1.0 / (2.0 * n_el)
    loss, rmb, beam = [], [], []
    u_jam = _jammer_spatial_freqs(scn)
    for rec in records:
        for dw in rec.result.dwells:
            if not dw.sinr_db:
                continue
            if smi:
                opt, ada = np.asarray(dw.sinr_opt_db), np.asarray(dw.sinr_db)
                loss.extend(10.0 ** ((ada - opt) / 10.0))
                rmb.extend([physical.smi_loss_mean(n_el * dw.n_pulses, K)] * opt.size)
            if u_jam.size and np.min(np.abs(d * math.sin(dw.look_rad) - u_jam)) < half_beam:
                beam.extend(dw.sinr_db)
    out: dict[str, float | None] = dict.fromkeys(PHYSICS_QUANTITIES)
    if loss:
        out["smi_loss_mean"] = float(np.mean(loss))
        out["smi_loss_rmb"] = float(np.mean(rmb))
        out["smi_loss_gap"] = out["smi_loss_mean"] - out["smi_loss_rmb"]
    out["jammer_beam_dwells"] = float(len(beam))
    if beam:
        out["jammer_beam_sinr_db"] = float(np.mean(beam))
    return out
