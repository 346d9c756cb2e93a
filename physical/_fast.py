"""Fast path of :func:`physical.process_cpi`: the same statistics as the plain per-bin loop.

Two parts, both exact up to rounding (no approximation is accepted unchecked):

* SMI quadratic forms (ANMF, AMF, Kelly) for a *chunk* of consecutive bins under test at
  once. Every window of the chunk contains the cells C common to all of them, so
  ``S_b = S_C + Z_b Z_b^H`` with Z_b the e = |W_b \\ C| other cells of bin b (e = 2(L - 1)
  for a chunk of L interior bins). One Cholesky factor ``S_C = L L^H`` whitens every
  snapshot, steering vector and extra cell of the chunk in one triangular solve (a large
  BLAS-3 call); then, by the Woodbury identity with the well-conditioned core
  ``G_b = I + Z~_b^H Z~_b`` (eigenvalues >= 1, S_b only *adds* to S_C),
  ``y^H S_b^{-1} y' = y~^H y~' - (Z~_b^H y~)^H G_b^{-1} (Z~_b^H y~')``,
  all Grams of the chunk from two matrix products and the G_b solves batched.
* The clutter subspace of the LR-ANMF (the paper's detector, Sec. ``Sec:RadJamInt``)
  tracked from bin to bin by Rayleigh-Ritz on an enriched basis. Between consecutive
  bins ``S' = S + A diag(c) A^H`` with A the a ~ 4 cells that
  enter (c = +1) and leave (c = -1). If U (n, r) spans an invariant subspace of S, every
  eigenvector of S' with eigenvalue mu outside the spectrum of S on the complement is
  ``u = U g + P (P S P - mu)^{-1} P A w`` (P = I - U U^H; secular equation), and the
  resolvent applied to P A is approximated by the block Krylov space
  ``K_k = span{P A, (P S' P) P A, ..., (P S' P)^{k-1} P A}`` with error ~ rho^-k,
  rho = (mu - c)/e + sqrt(((mu - c)/e)^2 - 1) for the noise eigenvalues in [c - e, c + e]
  (about one decade per block when mu / lambda_{r+1} ~ 3). Rayleigh-Ritz on span{U, K_k}
  costs k products of S' with a columns and one (r + a k)-dimensional eigh instead of an
  n-dimensional one; the blocks come from block Lanczos with full reorthogonalisation (a
  Chebyshev-recurrence basis orthonormalised once was cheaper but stalled near 1e-9 from
  rounding), and the caller adapts k to the residual. ``U^H S' U`` is
  ``diag(theta) + (U^H A) c (U^H A)^H`` by invariance (no product with the r columns).
  Residual check: for probes g (r, 4) with unit-modulus
  entries, ``||(S' U - U Theta) D g||`` estimates the Frobenius norm of the Davis-Kahan
  angle bounds res_i / (theta_i - lambda_{r+1}) (D = diag of 1 / gap); above ``tol`` (after
  the rounding floor a full eigh has too) the bin falls back to a full eigendecomposition,
  as it does every ``refresh`` bins and when more than ``max_change`` cells change.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.linalg import solve_triangular
from scipy.linalg.blas import zherk, ztrsm
from scipy.linalg.lapack import (
    dstein,
    dsterf,
    dstevd,
    zgeqrf,
    zhetrd,
    zpotrf,
    zungqr,
    zunmqr,
)

from .adaptive import estimate_rank, marchenko_pastur_edge

_EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class SMIChunk:
    """Quadratic forms of R_hat_b^{-1} = K S_b^{-1} for the L bins of a chunk (:func:`smi_chunk`).

    qxx : (L,) real, x_b^H R_hat_b^{-1} x_b; qvx : (L, D) complex, v^H R_hat_b^{-1} x_b;
    qvv : (L, D) real, v^H R_hat_b^{-1} v; S_C : (n, n) complex Hermitian, the sum over the
    chunk's common cells (with the load K * loading I), one Cholesky factorisation;
    common : (c,) indices of those cells.
    """

    qxx: np.ndarray
    qvx: np.ndarray
    qvv: np.ndarray
    S_C: np.ndarray
    common: np.ndarray


@dataclass(frozen=True, eq=False)
class TrackStep:
    """Outcome of one tracking step (:func:`track_subspace`).

    outcome : "tracked" (U, theta and lam_next set); "no-room" (no room for a Krylov block
    in the complement of U: a full eigh is cheap, not a failed step); "rank-left" (the rank
    left the tracked range: a failed step). U : (n, r') Ritz vectors or None; theta :
    (r',) their Ritz values, descending, or None; lam_next : the (r'+1)-th Ritz value or None.
    """

    outcome: Literal["tracked", "no-room", "rank-left"]
    U: np.ndarray | None = None
    theta: np.ndarray | None = None
    lam_next: float | None = None


@dataclass(frozen=True, eq=False)
class Residual:
    """Residual check of a subspace (:func:`subspace_residual`).

    estimate : estimated Frobenius norm of the Davis-Kahan angle bounds less the rounding
    floor (0 for r = 0, inf when theta_r <= lam_next); S_extra : (n, e) S @ extra, the
    columns that rode along in the product with S, or None when none were given.
    """

    estimate: float
    S_extra: np.ndarray | None = None


def smi_chunk(data, windows, xs, Vs, v_index, *, K, loading, max_extra):
    """Quadratic forms of R_hat^{-1} = K S_b^{-1} for a chunk of bins (see module doc).

    data : (B, n); windows : list of L index arrays; xs : (L, n) cells under test; Vs :
    (u, D, n) distinct steering sets; v_index : (L,) which set each bin uses. Returns an
    :class:`SMIChunk`, or None when the chunk's common cells leave S_C singular or some bin
    has more than ``max_extra`` other cells (S_C includes the load K * loading I).
    """
    n = data.shape[1]
    common = windows[0]
    for w in windows[1:]:
        common = np.intersect1d(common, w, assume_unique=True)
    extras = [np.setdiff1d(w, common, assume_unique=True) for w in windows]
    e = max(x.size for x in extras)
    if e > max_extra or (common.size < n and loading == 0):
        return None
    # S_C = Z_C^T conj(Z_C) by zherk (lower triangle, half the flops of a product)
    Sc = zherk(1.0, data[common].T, lower=1)
    if loading:
        Sc[np.diag_indices(n)] += K * loading
    Lc, info = zpotrf(Sc, lower=1, clean=1)
    if info != 0:
        return None
    Sc += np.tril(Sc, -1).conj().T  # the full Hermitian S_C for the LR-ANMF path
    union = np.unique(np.concatenate(extras)) if e else np.zeros(0, int)
    L, (u, D, _) = len(windows), Vs.shape
    rhs = np.concatenate([xs.T, Vs.reshape(u * D, n).T, data[union].T], axis=1)
    M = solve_triangular(Lc, rhs, lower=True, check_finite=False)
    Mx, Mv, Me = M[:, :L], M[:, L : L + u * D], M[:, L + u * D :]
    xx0 = np.sum(np.abs(Mx) ** 2, axis=0)
    vx0 = Mv.conj().T @ Mx  # (uD, L)
    vv0 = np.sum(np.abs(Mv) ** 2, axis=0)
    vcols = v_index[:, None] * D + np.arange(D)  # (L, D)
    qvx0 = vx0[vcols, np.arange(L)[:, None]]
    if not e:
        return SMIChunk(K * xx0, K * qvx0, K * vv0[vcols], Sc, common)
    Mez = np.concatenate([Me, np.zeros((n, 1))], axis=1)  # last column: padding (a no-op)
    Ge = Mez.conj().T @ Mez
    Gx = Mez.conj().T @ Mx
    Gv = Mez.conj().T @ Mv
    idx = np.full((L, e), union.size)
    for i, x in enumerate(extras):
        idx[i, : x.size] = np.searchsorted(union, x)
    Gb = Ge[idx[:, :, None], idx[:, None, :]]
    Gb[:, np.arange(e), np.arange(e)] += 1.0
    bx = Gx[idx, np.arange(L)[:, None]]  # (L, e)
    bv = Gv[idx[:, :, None], vcols[:, None, :]]  # (L, e, D)
    # G_b = L_b L_b^H (Hermitian positive definite): every correction is a quadratic form
    # b^H G_b^{-1} b' = (L_b^{-1} b)^H (L_b^{-1} b'), so one triangular solve per bin
    Lb = np.linalg.cholesky(Gb)
    rhs = np.concatenate([bx[:, :, None], bv], axis=2)  # (L, e, 1 + D)
    Y = np.empty_like(rhs)
    for i in range(L):
        Y[i] = ztrsm(1.0, Lb[i], rhs[i], lower=1)
    qxx = xx0 - np.sum(np.abs(Y[:, :, 0]) ** 2, axis=1)
    qvx = qvx0 - np.sum(Y[:, :, 1:].conj() * Y[:, :, :1], axis=1)
    qvv = vv0[vcols] - np.sum(np.abs(Y[:, :, 1:]) ** 2, axis=1)
    return SMIChunk(K * qxx, K * qvx, K * qvv, Sc, common)


def track_subspace(S, U, theta, A, c, *, blocks, rank, K):
    """One tracking step (module doc). U (n, r) orthonormal Ritz vectors with Ritz values
    theta (r,), invariant for S - A diag(c) A^H; S the updated matrix. Block Lanczos
    (:func:`_lanczos`) builds Q = [U, K] and H = Q^H S Q, whose eigh (:func:`_eigh_top`)
    gives the Ritz pairs; the rank (fixed, or "auto" by :func:`lr_rank` on the Ritz values) may grow
    by at most a. Returns a :class:`TrackStep`: "tracked" with U' (n, r'), theta' (r',)
    descending and the (r'+1)-th Ritz value; "rank-left" when the rank leaves the tracked
    range; "no-room" when there is no room for the Krylov blocks."""
    n, r = U.shape
    a = A.shape[1]
    lz = _lanczos(S, U, theta, A, c, blocks=blocks)
    if lz is None:
        return TrackStep("no-room")
    Q, H = lz
    ev, Y = _eigh_top(H, rank=rank, K=K, n=n, keep=min(r + a, n - 2))
    if Y is None:
        return TrackStep("rank-left")
    rr = Y.shape[1]
    return TrackStep("tracked", Q @ Y, ev[:rr], ev[rr])


def _eigh_top(H, *, rank, K, n, keep):
    """Eigenvalues (m,) descending and the eigenvectors (m, r') of the r' leading ones of
    the Hermitian H (lower triangle, F-ordered, overwritten), r' = :func:`lr_rank` of the
    eigenvalues (None when r' > keep or r' = m). Same algebra as zheevd, less work: the
    tridiagonal reduction (zhetrd), the tridiagonal eigenproblem in real arithmetic, and the
    Householder reflectors applied to only the r' vectors needed (zunmqr; zheevd's complex
    zstedc and back-transformation of all m vectors cost about twice as much at m ~ 80, and
    forming the reflectors' product by zungqr 15-25 % more). The tridiagonal step: for a
    full eigendecomposition (m = n, r' a small part of m) its eigenvalues alone (dsterf)
    and the r' leading vectors by inverse iteration (:func:`_tridiagonal_top`); for a
    Rayleigh-Ritz H (m < n, r' most of m) divide and conquer with all vectors (dstevd)."""
    m = H.shape[0]
    qr, d, e, tau, info = zhetrd(H, lower=1, lwork=32 * m, overwrite_a=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"zhetrd failed with info = {info}")
    z = None
    if m < n:
        w, z, info = dstevd(d, e, compute_v=1)
        name = "dstevd"
    else:
        w, info = dsterf(d, e)
        name = "dsterf"
    if info != 0:
        raise np.linalg.LinAlgError(f"{name} failed with info = {info}")
    ev = w[::-1]
    rr = lr_rank(ev / K, rank=rank, K=K, n=n)
    if rr > keep or rr >= m:
        return ev, None
    Y = np.empty((m, rr), dtype=complex, order="F")
    if rr:  # H = Qt T Qt^H, Qt = diag(1, Qs), Qs the reflectors of zhetrd(lower) below row 0
        Y[:] = z[:, m - rr :][:, ::-1] if z is not None else _tridiagonal_top(d, e, w, rr)
        Y[1:], _, info = zunmqr("L", "N", qr[1:, :-1], tau, Y[1:], lwork=32 * rr)
        if info != 0:
            raise np.linalg.LinAlgError(f"zunmqr failed with info = {info}")
    return ev, Y


#: r'/m above which dstevd (all m vectors, ~40 ns m^2) beats dstein (~90 ns m per vector)
#: for the leading r' tridiagonal eigenvectors (measured at m = 60-128, one thread)
INVERSE_ITERATION_MAX_SHARE = 0.45


def _tridiagonal_top(d, e, w, rr):
    """Eigenvectors (m, rr), descending, of the rr largest eigenvalues of the real symmetric
    tridiagonal T (diagonal d, off-diagonal e, eigenvalues w ascending) by inverse iteration
    (dstein, reorthogonalised within clusters): at m = 128, r' = 17, 0.18 ms + dsterf's
    0.22 ms against dstevd's 0.64 ms for all vectors. T taken as one block: where it splits
    (an |e_i| at rounding level), dstein does not converge, or r' is over
    INVERSE_ITERATION_MAX_SHARE of m, dstevd with all vectors instead."""
    m = d.size
    split = np.any(np.abs(e) <= _EPS * (np.abs(d[:-1]) + np.abs(d[1:])))
    if split or rr > INVERSE_ITERATION_MAX_SHARE * m:
        return _tridiagonal_all(d, e)[:, m - rr :][:, ::-1]
    iblock = np.ones(m, dtype=np.int32)
    isplit = np.zeros(m, dtype=np.int32)
    isplit[0] = m
    z, info = dstein(d, e, w[m - rr :], iblock, isplit)
    if info != 0:
        return _tridiagonal_all(d, e)[:, m - rr :][:, ::-1]
    return z[:, ::-1]


def _tridiagonal_all(d, e):
    """All eigenvectors (m, m), ascending, of the tridiagonal (d, e) by divide and conquer."""
    _, z, info = dstevd(d, e, compute_v=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dstevd failed with info = {info}")
    return z


def _lanczos(S, U, theta, A, c, *, blocks):
    """Block Lanczos in the complement of U with full reorthogonalisation: the projection
    coefficients C_j = Q^H (S K_j) of each new block against [U, K_0..K_j] give the row
    block j of H = Q^H S Q left of the diagonal, so H needs no further product with S; one
    projection pass, a second only for columns that lost more than 90 % of their norm in it
    (CGS with the 'twice is enough' test), then Cholesky QR (:func:`_cholqr`). The first
    block P A (A has large components in U) by CGS2 and Householder QR.
    ``U^H S U = diag(theta) + (U^H A) c (U^H A)^H`` by invariance (no product with the r
    columns). Returns (Q (n, m) F-ordered, H (m, m) with the lower triangle and the leading
    r x r block set), m = r + a * blocks, or None when there is no room for the blocks."""
    n, r = U.shape
    a = A.shape[1]
    blocks = min(blocks, (n - r) // a - 1)  # leave room: K must not exhaust the complement
    if blocks < 1:
        return None
    m = r + a * blocks
    Q = np.empty((n, m), dtype=complex, order="F")
    Qh = np.empty((m, n), dtype=complex)  # Q^H, kept alongside (no conjugate copies)
    Q[:, :r] = U
    np.conjugate(U.T, out=Qh[:r])
    H = np.zeros((m, m), dtype=complex, order="F")
    UA = Qh[:r] @ A
    H[:r, :r] = (UA * c) @ UA.conj().T
    H[np.arange(r), np.arange(r)] += theta
    Kb = _orth_block(A, Q[:, :r], Qh[:r])
    Q[:, r : r + a] = Kb
    np.conjugate(Kb.T, out=Qh[r : r + a])
    for j in range(blocks):
        lo, hi = r + a * j, r + a * (j + 1)
        W = S @ Q[:, lo:hi]
        C = Qh[:hi] @ W  # (hi, a): [U, K_0..K_j]^H S K_j
        np.conjugate(C.T, out=H[lo:hi, :hi])  # row block j of the lower triangle
        if j + 1 < blocks:
            W -= Q[:, :hi] @ C
            Kb = _cholqr(W, C, Q[:, :hi], Qh[:hi])
            Q[:, hi : hi + a] = Kb
            np.conjugate(Kb.T, out=Qh[hi : hi + a])
    return Q, H


def _cholqr(W, C, Q, Qh):
    """Orthonormal basis of W = W0 - Q C (W0 projected once off the orthonormal columns of
    Q, C = Qh W0). A second projection when a column kept less than 10 % of its norm
    (|w0|^2 = |w|^2 + |c|^2), then Cholesky QR W = K R; :func:`_orth_block` (CGS2,
    Householder QR, another pass after a near rank loss) when R is ill-conditioned (the
    loss of orthogonality of Cholesky QR grows as cond^2)."""
    G = W.conj().T @ W
    g = G.diagonal().real
    Ca = np.abs(C)  # |c|^2 > 99 |w|^2  <=>  |w|^2 < 0.01 |w0|^2 (few small calls: per block)
    if ((Ca * Ca).sum(axis=0) > 99.0 * g).any():
        W -= Q @ (Qh @ W)
        G = W.conj().T @ W
    R, info = zpotrf(G, lower=0, clean=1, overwrite_a=1)
    d = np.abs(R.diagonal())
    if info != 0 or d.min() < 0.05 * d.max():
        return _orth_block(W, Q, Qh)
    return ztrsm(1.0, R, W, side=1, lower=0, overwrite_b=1)


def _orth_block(W, Q, Qh):
    """Orthonormal basis of W projected off the orthonormal columns of Q (Qh = Q^H) by
    CGS2 and QR; one more pass if W had (nearly) lost rank, so that it stays orthogonal."""
    W = W - Q @ (Qh @ W)
    W = W - Q @ (Qh @ W)
    Kb, d = _qr(W)
    if d.min() < 1e-6 * max(d.max(), 1e-300):
        Kb, _ = _qr(Kb - Q @ (Qh @ Kb))
    return Kb


def _qr(W):
    """Householder QR of a thin W (n, a) by LAPACK directly (less overhead than
    np.linalg.qr for a = 4): returns Q (n, a) and |diag R| (a,)."""
    qr, tau, _, info = zgeqrf(W)
    if info != 0:
        raise np.linalg.LinAlgError(f"zgeqrf failed with info = {info}")
    d = np.abs(np.diag(qr[: W.shape[1]]))
    q, _, info = zungqr(qr, tau)
    if info != 0:
        raise np.linalg.LinAlgError(f"zungqr failed with info = {info}")
    return q, d


_PROBES = np.exp(2j * np.pi * 0.6180339887 * np.outer(np.arange(512), np.arange(1, 5)) ** 1.5)


def subspace_residual(S, U, theta, lam_next, *, extra=None):
    """Estimated Frobenius norm of the Davis-Kahan angle bounds ||S u_i - theta_i u_i|| /
    (theta_i - lam_next) from 4 probes (E|g_i|^2 = 1), less the rounding floor
    eps theta_1 sqrt(sum_i gap_i^-2) of the residual computed in floating point (measured:
    the exact eigh of the benchmark's R_hat gives 1.3e-11 against a floor of 3e-11).
    ``extra`` (n, e) columns ride along in the same product with S: returns a
    :class:`Residual` (the estimate, S @ extra or None)."""
    n, r = U.shape
    g = _PROBES[:r] if r <= _PROBES.shape[0] else np.ones((r, 1))
    gap = theta - lam_next
    if r == 0 or gap[-1] <= 0:
        return Residual(0.0 if r == 0 else np.inf, None if extra is None else S @ extra)
    g = g / gap[:, None]
    Ug = U @ g
    k = g.shape[1]
    SX = S @ (Ug if extra is None else np.concatenate([Ug, extra], axis=1))
    Rg = SX[:, :k] - U @ (theta[:, None] * g)
    est = np.sqrt(np.mean(np.sum(np.abs(Rg) ** 2, axis=0)))
    floor = _EPS * theta[0] * np.sqrt(np.sum(1.0 / gap**2))
    return Residual(max(est - floor, 0.0), None if extra is None else SX[:, k:])


def lr_rank(theta_R, *, rank, K, n):
    """Rank used for the LR-ANMF from the Ritz/eigen values of R_hat (descending)."""
    if rank == "auto":
        lam = np.concatenate([theta_R, np.zeros(n - theta_R.size)])
        return min(estimate_rank(lam, K=K), n - 2)
    return int(rank)


def noise_edge(K, n):
    """Marchenko-Pastur upper edge of the noise eigenvalues of R_hat (unit noise power)."""
    return marchenko_pastur_edge(n, K)
