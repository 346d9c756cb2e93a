r"""The detectors' statistics drawn from their laws, without data: the cheap fidelity's
shortcut of :func:`physical.process_cpi` for one cell under test (DESIGN §3).

Kelly, ANMF and AMF (exact; Kelly 1986, Kraut, Scharf & McWhorter 2001). Whiten by R_u and
rotate the steering vector onto the first axis; with L = K - n + 1, n = NM, and a signal
proportional to the steering vector with clairvoyant SINR rho (this CPI's echo):

    y = |sqrt(rho_K rho) + z|^2, z ~ CN(0, 1);  rho_K ~ Beta(L + 1, n - 1);  G ~ Gamma(L, 1)

independent, where G = S_{A.B} is the Schur complement of the training scatter matrix S and
rho_K = 1 / (1 + x_B^H S_BB^-1 x_B) Kelly's loss factor of the cell. Then, with R_hat = S/K,

    Kelly = y / (G + y),   ANMF = y / ((1 - rho_K) G + y),   AMF = K y / (rho_K G),

and their Pfa's at rho = 0 are the closed forms of :mod:`physical.threshold`.

LR-ANMF (approximate): with the clutter subspace of rank r known and white noise outside
it, the statistic is y / (y + G_r), y = |sqrt(rho_r) + z|^2, G_r ~ Gamma(n - r - 1, 1), rho_r
the SINR after the projection; with an estimated subspace :func:`detector_statistic_draw`
uses the estimated-subspace SINR for rho_r (its threshold (1 - pfa^(1/(n-r-1))) is the
known-subspace one, as in :func:`physical.process_cpi`). Checked against process_cpi by a
two-sample test (tests/physical/test_shortcut.py).
"""

from __future__ import annotations

import math

import numpy as np

SHORTCUT_DETECTORS = ("kelly", "anmf", "amf", "lr-anmf")


def detector_statistic_draw(
    detector: str,
    sinr,
    *,
    n: int,
    K: int,
    rng: np.random.Generator,
    rank=None,
) -> np.ndarray:
    """Statistics (T,) of ``detector`` in T cells under test with CPI SINRs ``sinr`` (T,)
    (module doc): the clairvoyant SINR of each cell's echo for Kelly / ANMF / AMF, the
    low-rank processor's SINR with ``rank`` (T,) or int for the LR-ANMF. n = NM, K training
    cells (K >= n for the SMI detectors)."""
    rho = np.atleast_1d(np.asarray(sinr, dtype=float))
    if np.any(rho < 0) or not np.all(np.isfinite(rho)):
        raise ValueError(f"detector_statistic_draw: sinr must be finite and >= 0, got {sinr!r}")
    T = rho.size
    z = (rng.standard_normal(T) + 1j * rng.standard_normal(T)) / math.sqrt(2.0)
    if detector == "lr-anmf":
        if rank is None:
            raise ValueError("detector_statistic_draw: lr-anmf needs rank")
        r = np.broadcast_to(np.asarray(rank, dtype=int), (T,))
        if np.any(r < 0) or np.any(r > n - 2):
            raise ValueError(f"detector_statistic_draw: rank must lie in [0, n-2], got {rank!r}")
        y = np.abs(np.sqrt(rho) + z) ** 2
        return y / (y + rng.gamma(n - r - 1.0, 1.0))
    if detector not in SHORTCUT_DETECTORS:
        raise ValueError(
            f"detector_statistic_draw: unknown detector {detector!r}; expected {SHORTCUT_DETECTORS}"
        )
    if K < n:
        raise ValueError(f"detector_statistic_draw: {detector} needs K >= n (K = {K}, n = {n})")
    L = K - n + 1
    rho_k = rng.beta(L + 1, n - 1, size=T)
    G = rng.gamma(L, 1.0, size=T)
    y = np.abs(np.sqrt(rho_k * rho) + z) ** 2
    if detector == "kelly":
        return y / (G + y)
    if detector == "anmf":
        return y / ((1.0 - rho_k) * G + y)
    return K * y / (rho_k * G)
