r"""The cheap fidelity's shortcut for a cell under test whose training cells hold other
targets' echoes (DESIGN §3): the law of the detector's statistic and of the weights' SINR
when c of the K training cells are x_j = e_j + z_j (e_j a target's echo, z_j ~ CN(0, R_u)).

SMI detectors (Kelly, ANMF, AMF) and SMI weights: exact. Whiten by R_u = L L^H (v, x, s,
e_j -> L^-1 .). The K - c target-free cells give W ~ CW_n(K - c, I), drawn by Bartlett's
decomposition W = T T^H (T lower triangular, |T_ii|^2 ~ Gamma(K - c - i, 1), i = 0..n-1,
T_ij ~ CN(0, 1) below the diagonal; O(n^2) draws), independent of the cell under test and
of the contaminated cells y_j = e_j + z_j, z_j ~ CN(0, I). With S = W + Y Y^H (Woodbury)

    S^-1 a = W^-1 a - W^-1 Y (I + Y^H W^-1 Y)^-1 Y^H W^-1 a,  W^-1 = T^-H T^-1,

and q(a, b) = a^H S^-1 b: Kelly = |q(v,x)|^2 / (q(v,v) (1 + q(x,x))), ANMF = |q(v,x)|^2 /
(q(v,v) q(x,x)), AMF = K |q(v,x)|^2 / q(v,v) (R_hat = S/K, the forms of
:mod:`physical.detect`), and the SMI weights' SINR |(S^-1 v)^H s|^2 / ||S^-1 v||^2 (the
whitened form of |w^H s|^2 / (w^H R_u w), w = R_hat^-1 v). Cost O(n^2 (3 + c)) per cell
against O(K n^2 + n^3) for the data. With c = 0 this is the law of
:func:`physical.detector_statistic_draw` and RMB's Beta loss.

Low rank (the LR-ANMF and the low-rank weights): approximate, and checked against
:func:`physical.process_window` by a two-sample test (tests/physical/test_contaminated.py).
The clutter subspace U_r of R_u (r = the rank rule's, as :func:`physical.target_sinr`'s
``low-rank-beta``) is taken as known, its estimate costing the Beta(K - r + 1, r) loss of
that method. Below it, R_hat's spectrum is that of the Schur complement S_22.1 / K of the
complement coordinates (where R_u = diag(lambda)): the sample space of the clutter
coordinates, a uniformly random r-dim subspace of C^K (their rows are Gaussian and
independent of the complement's), is projected out, leaving a CW(K - r - c, diag(lambda))
of the echo-free cells plus the c contaminated cells mixed by R^H R = (I - P)[cells, cells]
(O(m^3), m = n - r). That block is drawn in O(c^3), not from a K x r QR: with F a Haar
c-frame of C^K, F = Z (Z^H Z)^-1/2 for Z ~ CN(0, I) (K, c), its law is that of
F^H (I - P_0) F = (A + B)^-1/2 A (A + B)^-1/2, A = Z_a^H Z_a ~ CW_c(K - r, I) and
B = Z_b^H Z_b ~ CW_c(r, I) independent (Z's first K - r and last r rows; A by Bartlett's
factor, A = T_a T_a^H, so R = T_a^H (A + B)^-1/2), the complex matrix Beta(K - r, r). Only
R^H R matters: R -> Q R (Q unitary) leaves the law of Y Y^H unchanged (the noise's rows are
isotropic). With c = 0 nothing is projected. The eigenvalues of this R_hat above the rank
threshold (``rank = "auto"``; a fixed rank keeps the r largest of the clutter's and these)
add their eigenvectors to the projected subspace; when threshold x I - R_hat has a Cholesky
factor, none is above it (Sylvester's inertia) and the eigendecomposition is skipped. The
weights' SINR is that of the projection on the true R_u times the loss; the LR-ANMF
statistic is the known-subspace law of :func:`physical.detector_statistic_draw` with that
SINR and rank. Neglected: the tilt of the
estimated clutter subspace by a sub-threshold contaminant, and a second target in the cell
under test itself (the SMI path adds its echo to x). Against process_window (NM = 128,
K = 256, three 24-dB contaminants near the target's angle-Doppler, 60 trials): Pd 0.70 vs
0.78, mean SINR loss 0.707 vs 0.654 (KS rejects: the neglected tilt), mean rank 23.37 vs
23.25.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh, solve_triangular
from scipy.linalg.blas import zherk
from scipy.linalg.lapack import zpotrf

from .adaptive import rank_threshold
from .covariance import CachedCovariance
from .data import complex_normal
from .epoch import _cached_rank
from .shortcut import SHORTCUT_DETECTORS, detector_statistic_draw

CONTAMINATED_ADAPTIVE = ("smi", "low-rank")


@dataclass(frozen=True)
class ContaminatedDraw:
    """One cell under test: the detector's ``statistic``, the weights' SINR ``sinr``
    (linear, on the true R_u, for the mean-RCS signal) and the low-rank ``rank`` used (0
    when neither the detector nor the weights are low rank)."""

    statistic: float
    sinr: float
    rank: int


def bartlett_wishart_factor(n: int, dof: int, rng: np.random.Generator) -> np.ndarray:
    """Lower-triangular T (n, n) with T T^H ~ CW_n(dof, I) (complex Wishart, E = dof I):
    |T_ii|^2 ~ Gamma(dof - i, 1), T_ij ~ CN(0, 1) for i > j (Bartlett; needs dof >= n)."""
    if dof < n:
        raise ValueError(f"bartlett_wishart_factor: needs dof >= n (dof = {dof}, n = {n})")
    T = np.zeros((n, n), dtype=complex)
    T[_strict_lower(n)] = complex_normal(rng, (n * (n - 1) // 2,))
    T[np.diag_indices(n)] = np.sqrt(rng.gamma(dof - np.arange(n), 1.0))
    return T


@functools.lru_cache(maxsize=64)
def _strict_lower(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tril_indices(n, -1)


def cells_complement_factor(K: int, r: int, c: int, rng: np.random.Generator) -> np.ndarray:
    """R (c, c) with R^H R distributed as the first c cells' block (I - P)[:c, :c] of
    I - P, P the orthogonal projection onto a uniformly random r-dim subspace of C^K:
    R = T_a^H (A + B)^-1/2, A = T_a T_a^H ~ CW_c(K - r, I) (Bartlett), B ~ CW_c(r, I)
    (module doc). O(c^3 + r c) against the K x r QR's O(K r^2)."""
    if c == 0:
        return np.zeros((0, 0), dtype=complex)
    Ta = bartlett_wishart_factor(c, K - r, rng)
    Tb = bartlett_wishart_factor(c, r, rng) if r >= c else complex_normal(rng, (c, r))
    S = Ta @ Ta.conj().T + Tb @ Tb.conj().T
    if c == 1:  # (A + B)^-1/2 of a scalar
        return Ta.conj().T / np.sqrt(S.real)
    s, Q = np.linalg.eigh(S)
    return Ta.conj().T @ ((Q / np.sqrt(s)) @ Q.conj().T)


def _smi_forms(v, x, s, Y, K: int, rng):
    """(q(v,x), q(v,v), q(x,x), SMI SINR) in whitened coordinates (module doc)."""
    n, c = v.size, Y.shape[1]
    T = bartlett_wishart_factor(n, K - c, rng)
    A = np.column_stack([v, x, s, Y])
    U = solve_triangular(
        T, solve_triangular(T, A, lower=True, check_finite=False), lower=True, trans="C"
    )  # W^-1 A
    Sa = U[:, :3]
    if c:
        M = A[:, 3:].conj().T @ U  # Y^H W^-1 A  (c, 3 + c)
        core = np.eye(c) + M[:, 3:]
        Sa = Sa - U[:, 3:] @ np.linalg.solve(core, M[:, :3])
    sv, sx = Sa[:, 0], Sa[:, 1]
    qvx = np.vdot(v, sx)
    qvv = float(np.real(np.vdot(v, sv)))
    qxx = float(np.real(np.vdot(x, sx)))
    sinr = float(np.abs(np.vdot(sv, s)) ** 2 / np.real(np.vdot(sv, sv)))
    return qvx, qvv, qxx, sinr


def _all_below(R: np.ndarray, thr: float) -> bool:
    """Every eigenvalue of the Hermitian R (its upper triangle) is below thr: thr I - R has
    a Cholesky factor."""
    _, info = zpotrf(thr * np.eye(R.shape[0]) - R, lower=False, overwrite_a=True, clean=False)
    return info == 0


def _low_rank(entry: CachedCovariance, v, s, echoes, K: int, rank, rng):
    """(SINR with the Beta loss, rank) of the low-rank processor (module doc), unwhitened."""
    lam, U, _ = entry.eigen()
    n = v.size
    r0 = min(_cached_rank(entry, K) if rank == "auto" else int(rank), n - 2)
    m = n - r0
    Un, d = U[:, :m], np.sqrt(lam[:m])  # the complement: R_u = diag(lam) there
    c = echoes.shape[0]
    # Below the clutter, R_hat's spectrum is that of the Schur complement S_22.1 / K: the
    # complement's data with the sample space of the clutter coordinates (a uniformly
    # random r0-dim subspace of C^K, the clutter's rows being Gaussian) projected out.
    # Its K - r0 - c echo-free dimensions give a Wishart; the c contaminated cells enter
    # mixed by R^H R = (I - P)[cells, cells].
    Rm = cells_complement_factor(K, r0, c, rng)
    T = d[:, None] * bartlett_wishart_factor(m, K - r0 - c, rng)
    if c:
        Y = Un.conj().T @ (Rm @ echoes).T + d[:, None] * complex_normal(rng, (m, c))
        T = np.column_stack([T, Y])
    R_hat = zherk(1.0 / K, T)  # T T^H / K, upper triangle only (read with lower=False)
    if rank == "auto":
        thr = rank_threshold(n, K)
        if _all_below(R_hat, thr):
            mu, V = np.zeros(0), np.zeros((m, 0))
        else:
            mu, V = eigh(R_hat, lower=False, subset_by_value=(thr, np.inf), driver="evr")
    elif r0 == 0:  # a fixed rank of 0: no projection
        mu, V = np.zeros(0), np.zeros((m, 0))
    else:  # a fixed rank: the r largest of the clutter and the complement's sample spikes
        mu, V = eigh(R_hat, lower=False, subset_by_index=(m - min(r0, m), m - 1), driver="evr")
        vals = np.r_[lam[m:], mu]
        top = np.argsort(vals)[::-1][: int(rank)]
        n_sp = int(np.sum(top >= r0))
        keep_cl = np.sort(top[top < r0])
        mu, V = mu[mu.size - n_sp :], V[:, V.shape[1] - n_sp :]
        r0 = keep_cl.size
    spikes = Un @ V
    r = min(r0 + spikes.shape[1], n - 2)
    Q = np.column_stack([U[:, n - r0 :], spikes])[:, :r]
    w = v - Q @ (Q.conj().T @ v)
    sinr = float(np.abs(np.vdot(w, s)) ** 2 / np.real(np.vdot(w, entry.covariance @ w)))
    loss = rng.beta(max(K - r0 + 1, 1), max(r0, 1e-12))  # the clutter subspace's estimate
    return sinr * loss, r


def check_draw(fn: str, detector: str, adaptive: str | None, allowed: tuple[str, ...]) -> None:
    """ValueError naming ``fn`` unless ``detector`` has a shortcut and ``adaptive`` is None
    or one of ``allowed`` (the draws of this module and :mod:`physical.texture`)."""
    if detector not in SHORTCUT_DETECTORS:
        raise ValueError(f"{fn}: unknown detector {detector!r}")
    if adaptive is not None and adaptive not in allowed:
        raise ValueError(f"{fn}: adaptive must be one of {allowed}, got {adaptive!r}")


def contaminated_draw(
    entry: CachedCovariance,
    *,
    detector: str,
    adaptive: str,
    steering: np.ndarray,
    echo: np.ndarray,
    mean_signal: np.ndarray,
    training_echoes: np.ndarray,
    K: int,
    rank,
    fluctuation: float,
    rng: np.random.Generator,
) -> ContaminatedDraw:
    """The statistic of ``detector`` and the SINR of the ``adaptive`` weights for one cell
    under test (module doc). steering v (n,); echo : this CPI's echo in the cell under test
    (n,) (with any other target of the same bin); mean_signal s (n,); training_echoes
    (c, n) the echoes in c of the K training cells; rank : "auto" or an int (low rank);
    fluctuation : this CPI's coherent power factor (the low-rank law's SINR scale);
    adaptive None: the statistic only (``sinr`` NaN), for weights this module does not
    model (loaded SMI)."""
    check_draw("contaminated_draw", detector, adaptive, CONTAMINATED_ADAPTIVE)
    n = steering.size
    E = np.asarray(training_echoes, dtype=complex).reshape(-1, n)
    c = E.shape[0]
    stat, sinr = None, math.nan
    rk = 0
    if detector != "lr-anmf" or adaptive == "smi":
        if K - c < n:
            raise ValueError(f"contaminated_draw: SMI needs K - c >= n (K = {K}, c = {c}, n = {n})")
        W = solve_triangular(
            entry.cholesky,
            np.column_stack([steering, echo, mean_signal, E.T]),
            lower=True,
            check_finite=False,
        )
        x = W[:, 1] + complex_normal(rng, (n,))
        Y = W[:, 3:] + complex_normal(rng, (n, c))
        qvx, qvv, qxx, sinr_smi = _smi_forms(W[:, 0], x, W[:, 2], Y, K, rng)
        num = float(np.abs(qvx) ** 2)
        if detector == "kelly":
            stat = num / (qvv * (1.0 + qxx))
        elif detector == "anmf":
            stat = num / (qvv * qxx)
        elif detector == "amf":
            stat = K * num / qvv
        if adaptive == "smi":
            sinr = sinr_smi
    if detector == "lr-anmf" or adaptive == "low-rank":
        lr_sinr, rk = _low_rank(entry, steering, mean_signal, E, K, rank, rng)
        if detector == "lr-anmf":
            stat = float(
                detector_statistic_draw(
                    "lr-anmf", lr_sinr * fluctuation, n=n, K=K, rng=rng, rank=rk
                )[0]
            )
        if adaptive == "low-rank":
            sinr = lr_sinr
    return ContaminatedDraw(float(stat), float(sinr), int(rk))
