"""Adaptive processing from K training cells: sample covariance, SMI, loading, low rank.

Normalisation: :func:`sample_covariance` returns the maximum-likelihood estimate
``R_hat = S / K`` with ``S = sum_k z_k z_k^H`` (plus an optional diagonal load), in the
same units as R_u. The detectors in :mod:`physical.detect` take this R_hat; the AMF's
threshold depends on the normalisation (``eta(R_hat) = K eta(S)``), ANMF's, Kelly's and the
LR-ANMF's do not (see :func:`physical.detection_threshold`).
"""

from __future__ import annotations

import numpy as np

from ._checks import as_covariance, last_dim


def sample_covariance(
    Z: np.ndarray, *, loading: float = 0.0, allow_singular: bool = False
) -> np.ndarray:
    """R_hat = (1/K) sum_k z_k z_k^H + loading * I.

    Z : (..., K, NM) complex training snapshots (pulse-major), guard cells already removed
    loading : diagonal load delta >= 0 (units of the noise power per element per pulse)
    allow_singular : permit K < NM without loading (e.g. for the low-rank processor)
    Returns (..., NM, NM) complex Hermitian. Raises ValueError for K < NM with no loading
    (R_hat would be singular) unless ``allow_singular``. Cost O(K (NM)^2).
    """
    Z = np.asarray(Z)
    if Z.ndim < 2:
        raise ValueError(f"sample_covariance: Z must have shape (..., K, NM), got {Z.shape}")
    K, n = Z.shape[-2:]
    if not (np.isfinite(loading) and loading >= 0):
        raise ValueError(f"sample_covariance: loading must be >= 0, got {loading!r}")
    if K < n and loading == 0 and not allow_singular:
        raise ValueError(
            f"sample_covariance: K = {K} training cells < NM = {n} makes the sample covariance "
            f"singular; add diagonal loading, use more cells, or pass allow_singular=True"
        )
    R = np.swapaxes(Z, -1, -2) @ Z.conj() / K
    R = 0.5 * (R + np.conj(np.swapaxes(R, -1, -2)))
    if loading:
        R = R + loading * np.eye(n)
    return R


def smi_weights(R_hat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """SMI (or loaded-SMI) weights w = R_hat^{-1} v (Reed, Mallett & Brennan 1974).

    R_hat : (..., NM, NM); v : (..., NM) or (D, NM) with R_hat (NM, NM). Returns like v.
    """
    R_hat = as_covariance(R_hat, "smi_weights: R_hat")
    v = last_dim(v, R_hat.shape[-1], "smi_weights: v")
    if R_hat.ndim == 2:
        return np.linalg.solve(R_hat, v.reshape(-1, v.shape[-1]).T).T.reshape(v.shape)
    return np.linalg.solve(R_hat, v[..., None])[..., 0]


def clutter_subspace(R_hat: np.ndarray, *, rank: int) -> np.ndarray:
    """Orthonormal basis (..., NM, r) of the r principal eigenvectors of R_hat."""
    R_hat = as_covariance(R_hat, "clutter_subspace: R_hat", check_pd=False)
    n = R_hat.shape[-1]
    if not isinstance(rank, int | np.integer) or not 0 <= rank < n:
        raise ValueError(
            f"clutter_subspace: rank must be an int in [0, NM) = [0, {n}), got {rank!r}"
        )
    _, U = np.linalg.eigh(R_hat)
    return U[..., n - rank :]


def low_rank_weights(
    R_hat: np.ndarray | None,
    v: np.ndarray,
    *,
    rank: int | None = None,
    subspace: np.ndarray | None = None,
) -> np.ndarray:
    """Eigencanceler weights w = P_perp v, P_perp = I - U_r U_r^H (Haimovich 1996).

    R_hat : (NM, NM) or (..., NM, NM) with ``rank`` r (U_r its r principal eigenvectors), or
    ``subspace`` U_r (NM, r) orthonormal, given; v : (..., NM). Returns like v.
    """
    if subspace is not None:
        U = np.asarray(subspace)
    elif R_hat is None or rank is None:
        raise ValueError("low_rank_weights: give R_hat with rank, or subspace")
    else:
        U = clutter_subspace(R_hat, rank=rank)
    v = last_dim(v, U.shape[-2], "low_rank_weights: v")
    if U.ndim == 2:
        return v - (v @ U.conj()) @ U.T
    proj = np.einsum("...ir,...i->...r", U.conj(), v)
    return v - np.einsum("...ir,...r->...i", U, proj)


def marchenko_pastur_edge(n: int, K: int, *, noise_power: float = 1.0) -> float:
    """Upper edge sigma^2 (1 + sqrt(n/K))^2 of the white-noise sample-eigenvalue spectrum."""
    return noise_power * (1.0 + np.sqrt(n / K)) ** 2


def rank_threshold(n: int, K: int, *, noise_power: float = 1.0, margin: float = 1.5) -> float:
    """The eigenvalue above which :func:`estimate_rank` counts a clutter eigenvalue:
    ``margin`` x the Marchenko-Pastur edge of R_hat = S/K for n = NM and K cells."""
    if not (margin >= 1):
        raise ValueError(f"estimate_rank: margin must be >= 1, got {margin!r}")
    return margin * marchenko_pastur_edge(n, K, noise_power=noise_power)


def estimate_rank(
    eigenvalues: np.ndarray, *, K: int, noise_power: float = 1.0, margin: float = 1.5
) -> int:
    """Clutter rank from a measured eigen-spectrum: the number of eigenvalues of R_hat above
    ``margin`` x the Marchenko-Pastur edge sigma^2 (1 + sqrt(NM/K))^2.

    eigenvalues : (NM,) eigenvalues of R_hat = S/K (any order); noise_power : sigma^2 (1 for
    noise-normalised data). The margin keeps the largest white-noise eigenvalue below the
    threshold (its fluctuations around the edge are O(K^{-2/3})).
    """
    lam = np.asarray(eigenvalues, dtype=float)
    if lam.ndim != 1:
        raise ValueError(f"estimate_rank: eigenvalues must be 1-D, got shape {lam.shape}")
    thr = rank_threshold(lam.size, K, noise_power=noise_power, margin=margin)
    return int(np.sum(lam > thr))


def brennan_rank(n_elements: int, n_pulses: int, beta: float) -> int:
    """Brennan's rule min(NM, N + beta (M - 1)) (exact for integer beta, d = lambda/2, no
    crab, no ICM); rounded to the nearest integer."""
    return int(min(n_elements * n_pulses, round(n_elements + beta * (n_pulses - 1))))
