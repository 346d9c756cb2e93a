r"""Compound-Gaussian clutter in the cheap fidelity: one cell under test and its K training
cells drawn with their textures, and the named detector and weights on them (DESIGN §3).

The full CPI's model (:func:`physical.process_window`): in range bin b the clutter is
scaled by sqrt(tau_b), tau_b ~ Gamma(nu, 1/nu) (mean 1: R_u is the texture average), noise
and jammers are not, x_b = sqrt(tau_b) F_c g_b + L_n h_b (R_c = F_c F_c^H, R_u - R_c =
L_n L_n^H, :func:`physical.clutter_split`). Given the textures the K training cells are
independent but not identically distributed, CN(0, tau_k R_c + R_u - R_c): their scatter
is no Wishart, and no closed law of the statistics given the textures is known to us (the
Bartlett + Woodbury draw of :mod:`physical.contaminated` needs one covariance for all
cells). So this shortcut is exact by construction rather than by a law: it draws the
textures, then the K + 1 cells the detector reads (the cell under test with its echo,
the training cells with any other target's echo in them), and runs the same statistics
as :func:`physical.process_cpi` (:mod:`physical.detect`; the LR-ANMF on the leading
eigenvectors of R_hat = S / K with the rank rule of :func:`physical.estimate_rank`) and
the same weights as ``process_window`` (SMI, loaded SMI, or low rank on that subspace),
whose SINR is |w^H s|^2 / (w^H R_u w) on the texture-averaged R_u. Cost O(K n (n + r_c) +
n^3) per cell under test (r_c the clutter factor's rank; 75 of n = 128 on the default
scene): no window of K + 2G + 1 + 2 margin bins, no margin bins' eigendecompositions, no
shared windows. Checked against ``process_window`` by a seeded two-sample test per
detector (tests/physical/test_texture.py).
"""

from __future__ import annotations

import numpy as np

from .adaptive import estimate_rank, low_rank_weights, sample_covariance, smi_weights
from .contaminated import ContaminatedDraw, check_draw
from .data import complex_normal
from .detect import amf, anmf, kelly_glrt, lr_anmf
from .sinr import adaptive_sinr

TEXTURED_ADAPTIVE = ("smi", "loaded", "low-rank")


def textured_cells(split, n_cells: int, texture_shape: float, rng: np.random.Generator):
    """(n_cells, n) rows x_b = sqrt(tau_b) F_c g_b + L_n h_b, tau_b ~ Gamma(nu, 1/nu)
    (module doc); split = (F_c, L_n) of :func:`physical.clutter_split`. The full CPI's
    window draw (:func:`physical.process_window`) is this function."""
    if not (texture_shape > 0 and np.isfinite(texture_shape)):
        raise ValueError(f"textured_cells: texture_shape must be > 0, got {texture_shape!r}")
    Fc, Ln = split
    tau = rng.gamma(texture_shape, 1.0 / texture_shape, n_cells)
    clutter = complex_normal(rng, (n_cells, Fc.shape[1])) @ Fc.T
    return np.sqrt(tau)[:, None] * clutter + complex_normal(rng, (n_cells, Ln.shape[0])) @ Ln.T


def textured_draw(
    entry,
    split,
    *,
    detector: str,
    adaptive: str | None,
    steering: np.ndarray,
    echo: np.ndarray,
    mean_signal: np.ndarray,
    training_echoes: np.ndarray,
    K: int,
    rank,
    loading: float,
    texture_shape: float,
    rng: np.random.Generator,
) -> ContaminatedDraw:
    """The statistic of ``detector`` and the SINR of the ``adaptive`` weights for one cell
    under test in compound-Gaussian clutter (module doc). entry : the ring's cached R_u;
    split : its (F_c, L_n); steering v (n,); echo : this CPI's echo in the cell under test
    (n,); mean_signal s (n,); training_echoes (c, n) the echoes in c of the K training
    cells; rank : "auto" or an int (LR-ANMF, low-rank weights); loading : the loaded
    weights' diagonal load; adaptive None: the statistic only (``sinr`` NaN)."""
    check_draw("textured_draw", detector, adaptive, TEXTURED_ADAPTIVE)
    n = steering.size
    E = np.asarray(training_echoes, dtype=complex).reshape(-1, n)
    if E.shape[0] > K:
        raise ValueError(f"textured_draw: {E.shape[0]} training echoes for K = {K} cells")
    cells = textured_cells(split, K + 1, texture_shape, rng)
    x = cells[0] + echo
    Z = cells[1:]
    Z[: E.shape[0]] += E
    need_lr = detector == "lr-anmf" or adaptive == "low-rank"
    singular_ok = detector == "lr-anmf" and adaptive in (None, "low-rank")
    R_hat = sample_covariance(Z, allow_singular=singular_ok)
    V = steering[None, :]
    U = None
    r = 0
    if need_lr:  # the leading eigenvectors and the rank rule of process_cpi's plain loop
        lam, Ev = np.linalg.eigh(R_hat)
        r = min(estimate_rank(lam, K=K), n - 2) if rank == "auto" else int(rank)
        U = Ev[:, n - r :][:, ::-1]
    if detector == "lr-anmf":
        stat = lr_anmf(x[None], None, V, subspace=U)[0, 0]
    elif detector == "kelly":
        stat = kelly_glrt(x[None], R_hat, V, K=K)[0, 0]
    elif detector == "anmf":
        stat = anmf(x[None], R_hat, V)[0, 0]
    else:
        stat = amf(x[None], R_hat, V)[0, 0]
    sinr = np.nan
    if adaptive == "low-rank":
        w = low_rank_weights(None, steering, subspace=U)
    elif adaptive == "loaded":
        w = smi_weights(sample_covariance(Z, loading=loading), steering)
    elif adaptive == "smi":
        w = smi_weights(R_hat, steering)
    if adaptive is not None:
        sinr = float(adaptive_sinr(entry.covariance, w, mean_signal))
        sinr = sinr if np.isfinite(sinr) else 0.0
    used = r if detector == "lr-anmf" or adaptive == "low-rank" else 0
    return ContaminatedDraw(float(stat), float(sinr), int(used))
