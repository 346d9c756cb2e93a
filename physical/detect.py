"""Adaptive detectors, vectorised over range bins and Doppler hypotheses.

Every detector takes cells under test ``x`` (B, NM), the steering hypotheses ``V`` (D, NM)
and the estimate ``R_hat = S/K`` (:func:`physical.sample_covariance`) as (NM, NM), shared by
all bins, or (B, NM, NM), one per bin, and returns (B, D) float statistics.
With q(a, b) = a^H R_hat^{-1} b:

* AMF (Robey et al. 1992):           |q(v,x)|^2 / q(v,v)                (depends on 1/K scale)
* ANMF / ACE (Kraut & Scharf 1999):  |q(v,x)|^2 / (q(v,v) q(x,x))       in [0, 1]
* Kelly's GLRT (Kelly 1986):         |q(v,x)|^2 / (q(v,v) (K + q(x,x))) in [0, 1]; with the
  unnormalised S this is Kelly's |v^H S^-1 x|^2 / (v^H S^-1 v (1 + x^H S^-1 x))
* LR-ANMF (paper, Jain 2023):        |v^H P x|^2 / ((v^H P v)(x^H P x)), P = I - U_r U_r^H
  the projector orthogonal to the r principal eigenvectors of R_hat.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from ._checks import last_dim
from .adaptive import clutter_subspace

DETECTOR_NAMES = ("anmf", "amf", "kelly", "lr-anmf")


def _cells(x: np.ndarray, V: np.ndarray, n: int, who: str) -> tuple[np.ndarray, np.ndarray]:
    x = np.atleast_2d(last_dim(x, n, f"{who}: x"))
    V = np.atleast_2d(last_dim(V, n, f"{who}: V"))
    if x.ndim != 2 or V.ndim != 2:
        raise ValueError(f"{who}: x must be (B, NM) and V (D, NM), got {x.shape} and {V.shape}")
    return x.astype(complex, copy=False), V.astype(complex, copy=False)


def quadratic_forms(
    x: np.ndarray, R_hat: np.ndarray, V: np.ndarray, *, who: str = "detector"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q(v,x) (B, D) complex, q(v,v) (B, D) float, q(x,x) (B,) float) via a Cholesky
    factor of R_hat per bin (raises ValueError if R_hat is not positive definite).
    Cost per distinct R_hat: (NM)^3/3 + (NM)^2 (1 + D)."""
    R_hat = np.asarray(R_hat)
    if R_hat.ndim not in (2, 3) or R_hat.shape[-1] != R_hat.shape[-2]:
        raise ValueError(f"{who}: R_hat must be (NM, NM) or (B, NM, NM), got {R_hat.shape}")
    n = R_hat.shape[-1]
    x, V = _cells(x, V, n, who)
    B = x.shape[0]
    if R_hat.ndim == 3 and R_hat.shape[0] != B:
        raise ValueError(f"{who}: R_hat has {R_hat.shape[0]} bins but x has {B}")
    Rs = R_hat[None] if R_hat.ndim == 2 else R_hat
    try:
        Ls = np.linalg.cholesky(Rs)
    except np.linalg.LinAlgError:
        raise ValueError(f"{who}: R_hat is not positive definite") from None
    if R_hat.ndim == 2:
        Y = solve_triangular(Ls[0], np.concatenate([x.T, V.T], axis=1), lower=True)
        xt, vt = Y[:, :B].T, Y[:, B:].T  # (B, n), (D, n)
        qvx = vt.conj() @ xt.T  # (D, B)
        qvv = np.broadcast_to(np.sum(np.abs(vt) ** 2, axis=1)[None, :], (B, V.shape[0]))
        return qvx.T, np.ascontiguousarray(qvv), np.sum(np.abs(xt) ** 2, axis=1)
    qvx = np.empty((B, V.shape[0]), complex)
    qvv = np.empty((B, V.shape[0]))
    qxx = np.empty(B)
    rhs = np.concatenate([x[:, :, None], np.broadcast_to(V.T, (B, n, V.shape[0]))], axis=2)
    for b in range(B):
        Y = solve_triangular(Ls[b], rhs[b], lower=True)
        qvx[b] = Y[:, 1:].conj().T @ Y[:, 0]
        qvv[b] = np.sum(np.abs(Y[:, 1:]) ** 2, axis=0)
        qxx[b] = np.sum(np.abs(Y[:, 0]) ** 2)
    return qvx, qvv, qxx


def amf(x: np.ndarray, R_hat: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Adaptive matched filter |v^H R_hat^-1 x|^2 / (v^H R_hat^-1 v), R_hat = S/K. (B, D)."""
    qvx, qvv, _ = quadratic_forms(x, R_hat, V, who="amf")
    return np.abs(qvx) ** 2 / qvv


def anmf(x: np.ndarray, R_hat: np.ndarray, V: np.ndarray) -> np.ndarray:
    """ANMF / ACE |v^H R^-1 x|^2 / ((v^H R^-1 v)(x^H R^-1 x)) in [0, 1]; invariant to the
    scale of R_hat and of x. (B, D)."""
    qvx, qvv, qxx = quadratic_forms(x, R_hat, V, who="anmf")
    return np.abs(qvx) ** 2 / (qvv * qxx[:, None])


def kelly_glrt(x: np.ndarray, R_hat: np.ndarray, V: np.ndarray, *, K: int) -> np.ndarray:
    """Kelly's GLRT |v^H R^-1 x|^2 / ((v^H R^-1 v)(K + x^H R^-1 x)) with R_hat = S/K,
    equal to Kelly's form in S. (B, D) in [0, 1]."""
    if not isinstance(K, int | np.integer) or K < 1:
        raise ValueError(f"kelly_glrt: K must be an int >= 1, got {K!r}")
    qvx, qvv, qxx = quadratic_forms(x, R_hat, V, who="kelly_glrt")
    return np.abs(qvx) ** 2 / (qvv * (K + qxx[:, None]))


def lr_anmf(
    x: np.ndarray,
    R_hat: np.ndarray | None,
    V: np.ndarray,
    *,
    rank: int | None = None,
    subspace: np.ndarray | None = None,
) -> np.ndarray:
    """Low-rank ANMF |v^H P x|^2 / ((v^H P v)(x^H P x)), P = I - U U^H (paper, DESIGN §3).

    x : (B, NM); V : (D, NM); either R_hat (NM, NM) or (B, NM, NM) with ``rank`` r (U = its
    r principal eigenvectors), or ``subspace`` U (NM, r) or (B, NM, r) orthonormal.
    Returns (B, D) in [0, 1].
    """
    if subspace is None:
        if R_hat is None or rank is None:
            raise ValueError("lr_anmf: give R_hat with rank, or subspace")
        subspace = clutter_subspace(np.asarray(R_hat), rank=int(rank))
    U = np.asarray(subspace)
    if U.ndim not in (2, 3):
        raise ValueError(f"lr_anmf: subspace must be (NM, r) or (B, NM, r), got {U.shape}")
    n = U.shape[-2]
    x, V = _cells(x, V, n, "lr_anmf")
    if U.ndim == 3 and U.shape[0] != x.shape[0]:
        raise ValueError(f"lr_anmf: subspace has {U.shape[0]} bins but x has {x.shape[0]}")
    if U.ndim == 2:
        ux = x @ U.conj()  # rows (U^H x)^T   (B, r)
        uv = np.broadcast_to((V @ U.conj())[None], (x.shape[0], V.shape[0], U.shape[1]))
    else:
        ux = np.einsum("bir,bi->br", U.conj(), x)  # U^H x   (B, r)
        uv = np.einsum("bir,di->bdr", U.conj(), V)  # U^H v   (B, D, r)
    vx = (V.conj() @ x.T).T - np.einsum("bdr,br->bd", uv.conj(), ux)  # v^H P x
    vv = np.sum(np.abs(V) ** 2, axis=1)[None, :] - np.sum(np.abs(uv) ** 2, axis=2)
    xx = np.sum(np.abs(x) ** 2, axis=1) - np.sum(np.abs(ux) ** 2, axis=1)
    return np.abs(vx) ** 2 / (vv * xx[:, None])
