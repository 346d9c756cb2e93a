"""Input checks shared by the physical layer (clear errors naming the bad value)."""

from __future__ import annotations

import numpy as np


def as_covariance(R: np.ndarray, name: str = "R", *, check_pd: bool = True) -> np.ndarray:
    """Return R as a complex array (..., n, n); raise ValueError if it is not square,
    not Hermitian (relative 1e-8) or, with ``check_pd``, not positive definite."""
    R = np.asarray(R)
    if R.ndim < 2 or R.shape[-1] != R.shape[-2]:
        raise ValueError(f"{name} must have shape (..., n, n), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"{name} has non-finite entries")
    R = R.astype(complex, copy=False)
    scale = np.max(np.abs(R)) if R.size else 1.0
    herm = np.max(np.abs(R - np.conj(np.swapaxes(R, -1, -2)))) if R.size else 0.0
    if herm > 1e-8 * max(scale, 1e-300):
        raise ValueError(f"{name} is not Hermitian (max |R - R^H| = {herm:.3g})")
    if check_pd:
        try:
            np.linalg.cholesky(R)
        except np.linalg.LinAlgError:
            w = np.linalg.eigvalsh(R)
            raise ValueError(
                f"{name} is not positive definite (smallest eigenvalue {np.min(w):.3g})"
            ) from None
    return R


def last_dim(x: np.ndarray, n: int, name: str) -> np.ndarray:
    x = np.asarray(x)
    if x.ndim < 1 or x.shape[-1] != n:
        raise ValueError(f"{name} must have last dimension {n} (NM), got shape {x.shape}")
    return x


def check_pfa(pfa: float) -> float:
    if not (isinstance(pfa, int | float | np.floating) and 0.0 < float(pfa) < 1.0):
        raise ValueError(f"false-alarm probability must lie in (0, 1), got {pfa!r}")
    return float(pfa)
