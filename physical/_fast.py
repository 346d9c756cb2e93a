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
* The LR-ANMF clutter subspace tracked from bin to bin by Rayleigh-Ritz on an enriched
  basis. Between consecutive bins ``S' = S + A diag(c) A^H`` with A the a ~ 4 cells that
  enter (c = +1) and leave (c = -1). If U (n, r) spans an invariant subspace of S, every
  eigenvector of S' with eigenvalue mu outside the spectrum of S on the complement is
  ``u = U g + P (P S P - mu)^{-1} P A w`` (P = I - U U^H; secular equation), and the
  resolvent applied to P A is approximated by the block Krylov space
  ``K_k = span{P A, (P S' P) P A, ..., (P S' P)^{k-1} P A}`` with error ~ rho^-k,
  rho = (mu - c)/e + sqrt(((mu - c)/e)^2 - 1) for the noise eigenvalues in [c - e, c + e]
  (about one decade per block when mu / lambda_{r+1} ~ 3). Rayleigh-Ritz on span{U, K_k}
  costs k products of S' with a columns and one (r + a k)-dimensional eigh instead of an
  n-dimensional one. ``U^H S' U`` is ``diag(theta) + (U^H A) c (U^H A)^H`` by invariance
  (no product with the r columns). Residual check: for probes g (r, 4) with unit-modulus
  entries, ``||(S' U - U Theta) D g||`` estimates the Frobenius norm of the Davis-Kahan
  angle bounds res_i / (theta_i - lambda_{r+1}) (D = diag of 1 / gap); above ``tol`` (after
  the rounding floor a full eigh has too) the bin falls back to a full eigendecomposition,
  as it does every ``refresh`` bins and when more than ``max_change`` cells change.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from .adaptive import estimate_rank, marchenko_pastur_edge

_EPS = np.finfo(float).eps


def smi_chunk(data, windows, xs, Vs, v_index, *, K, loading, max_extra):
    """Quadratic forms of R_hat^{-1} = K S_b^{-1} for a chunk of bins (see module doc).

    data : (B, n); windows : list of L index arrays; xs : (L, n) cells under test; Vs :
    (u, D, n) distinct steering sets; v_index : (L,) which set each bin uses. Returns
    (qxx (L,), qvx (L, D), qvv (L, D), factorisations) or None when the chunk's common
    cells leave S_C singular or some bin has more than ``max_extra`` other cells.
    """
    n = data.shape[1]
    common = windows[0]
    for w in windows[1:]:
        common = np.intersect1d(common, w, assume_unique=True)
    extras = [np.setdiff1d(w, common, assume_unique=True) for w in windows]
    e = max(x.size for x in extras)
    if e > max_extra or (common.size < n and loading == 0):
        return None
    Zc = data[common]
    Sc = Zc.T @ Zc.conj()
    if loading:
        Sc[np.diag_indices(n)] += K * loading
    try:
        Lc = np.linalg.cholesky(0.5 * (Sc + Sc.conj().T))
    except np.linalg.LinAlgError:
        return None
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
        return K * xx0, K * qvx0, K * vv0[vcols], 1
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
    sol = np.linalg.solve(Gb, np.concatenate([bx[:, :, None], bv], axis=2))
    qxx = xx0 - np.real(np.sum(bx.conj() * sol[:, :, 0], axis=1))
    qvx = qvx0 - np.sum(bv.conj() * sol[:, :, :1], axis=1)
    qvv = vv0[vcols] - np.real(np.sum(bv.conj() * sol[:, :, 1:], axis=1))
    return K * qxx, K * qvx, K * qvv, 1


def _project_out(W, U, Uh):
    """W - U U^H W, twice (CGS2); U orthonormal, Uh = U^H (contiguous)."""
    W = W - U @ (Uh @ W)
    return W - U @ (Uh @ W)


def krylov_rayleigh_ritz(S, U, theta, A, c, *, blocks, n_keep, noise_hi):
    """One tracking step (module doc): U (n, r) invariant for S - A diag(c) A^H with Ritz
    values theta (r,); S the updated matrix; noise_hi an upper estimate of the noise
    eigenvalues of S. The Krylov blocks come from the Chebyshev recurrence
    W_{j+1} = 2 P (S' W_j) - W_{j-1}, S' = 2 S / noise_hi - I, which keeps every noise
    component bounded (a well-conditioned basis W, each block projected off U twice); the
    basis K = W L^{-H} (L L^H = W^H W) is never formed: Rayleigh-Ritz works with the small
    Gram factor, and S W is what the recurrence computed. Returns (Ritz values (m,)
    descending, Ritz vectors (n, n_keep)) of S on span{U, W}, m = r + a * blocks, or None
    when the block is numerically rank-deficient (the caller falls back)."""
    n, r = U.shape
    a = A.shape[1]
    blocks = min(blocks, (n - r) // a)  # the basis must stay orthonormal in C^n
    if blocks == 0:
        return None
    m = r + a * blocks
    Uh = np.ascontiguousarray(U.conj().T)
    W = _project_out(A, U, Uh)
    W = W / np.linalg.norm(W, axis=0)
    Ws, SWs = [W], []
    s2 = 2.0 / noise_hi
    for j in range(1, blocks + 1):
        SW = S @ Ws[-1]
        SWs.append(SW)
        if j == blocks:
            break
        Wn = _project_out(SW * s2 - Ws[-1], U, Uh)
        if j > 1:
            Wn = 2.0 * Wn - Ws[-2]
        Ws.append(Wn)
    Wm, SWm = np.concatenate(Ws, axis=1), np.concatenate(SWs, axis=1)
    Gr = Wm.conj().T @ Wm
    try:
        L = np.linalg.cholesky(0.5 * (Gr + Gr.conj().T))
    except np.linalg.LinAlgError:
        return None
    d = np.abs(np.diag(L))
    if d.min() < 1e-6 * d.max():
        return None
    Li = solve_triangular(L, np.eye(L.shape[0]), lower=True, check_finite=False)  # L^{-1}
    H = np.empty((m, m), dtype=complex)
    UA = Uh @ A
    H[:r, :r] = (UA * c) @ UA.conj().T
    H[np.arange(r), np.arange(r)] += theta
    Hc = (Uh @ SWm) @ Li.conj().T  # U^H S K
    H[:r, r:] = Hc
    H[r:, :r] = Hc.conj().T
    KSK = Li @ (Wm.conj().T @ SWm) @ Li.conj().T
    H[r:, r:] = 0.5 * (KSK + KSK.conj().T)
    ev, Y = np.linalg.eigh(H)
    ev, Y = ev[::-1], Y[:, ::-1]
    Yk = Y[:, :n_keep]
    return ev, U @ Yk[:r] + Wm @ (Li.conj().T @ Yk[r:])


_PROBES = np.exp(2j * np.pi * 0.6180339887 * np.outer(np.arange(512), np.arange(1, 5)) ** 1.5)


def subspace_residual(S, U, theta, lam_next):
    """Estimated Frobenius norm of the Davis-Kahan angle bounds ||S u_i - theta_i u_i|| /
    (theta_i - lam_next) from 4 probes (E|g_i|^2 = 1), less the rounding floor
    8 eps theta_1 sqrt(n) / gap of the residual computed in floating point."""
    n, r = U.shape
    if r == 0:
        return 0.0
    gap = theta - lam_next
    if gap[-1] <= 0:
        return np.inf
    g = _PROBES[:r] / gap[:, None] if r <= _PROBES.shape[0] else np.ones((r, 1)) / gap[:, None]
    Rg = S @ (U @ g) - U @ (theta[:, None] * g)
    est = np.sqrt(np.mean(np.sum(np.abs(Rg) ** 2, axis=0)))
    floor = 8.0 * _EPS * theta[0] * np.sqrt(n) * np.sqrt(np.sum(1.0 / gap**2))
    return max(est - floor, 0.0)


def lr_rank(theta_R, *, rank, K, n):
    """Rank used for the LR-ANMF from the Ritz/eigen values of R_hat (descending)."""
    if rank == "auto":
        lam = np.concatenate([theta_R, np.zeros(n - theta_R.size)])
        return min(estimate_rank(lam, K=K), n - 2)
    return int(rank)


def noise_edge(K, n):
    """Marchenko-Pastur upper edge of the noise eigenvalues of R_hat (unit noise power)."""
    return marchenko_pastur_edge(n, K)
