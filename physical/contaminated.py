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
from scipy.linalg.lapack import zlauum, zpotrf

from .adaptive import rank_threshold
from .covariance import CachedCovariance
from .data import complex_normal
from .epoch import _cached_rank
from .shortcut import SHORTCUT_DETECTORS, detector_statistic_draw
from .sinr import low_rank_loss_draw, projected_sinr

CONTAMINATED_ADAPTIVE = ("smi", "low-rank")


@dataclass(frozen=True)
class ContaminatedDraw:
    """One cell under test: the detector's ``statistic``, the weights' SINR ``sinr``
    (linear, on the true R_u, for the mean-RCS signal) and the low-rank ``rank`` used (0
    when neither the detector nor the weights are low rank)."""

    statistic: float
    sinr: float
    rank: int


def bartlett_wishart_factor(
    n: int, dof: int, rng: np.random.Generator, *, upper: bool = False
) -> np.ndarray:
    """Triangular T (n, n) with T T^H ~ CW_n(dof, I) (complex Wishart, E = dof I), by
    Bartlett's decomposition (needs dof >= n). Lower (default): |T_ii|^2 ~ Gamma(dof - i, 1),
    T_ij ~ CN(0, 1) for i > j. ``upper``: the same factor with the coordinates reversed,
    J T J (J the reversal; J W J ~ W), so |T_ii|^2 ~ Gamma(dof - n + 1 + i, 1) and T_ij ~
    CN(0, 1) for i < j; Fortran-ordered, the layout LAPACK's triangular products take."""
    if dof < n:
        raise ValueError(f"bartlett_wishart_factor: needs dof >= n (dof = {dof}, n = {n})")
    diag = np.sqrt(rng.gamma(dof - n + 1 + np.arange(n) if upper else dof - np.arange(n), 1.0))
    return _triangular(n, _complex_normals(rng, n * (n - 1) // 2), diag, upper=upper)


def _complex_normals(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size,) i.i.d. CN(0, 1): pairs of standard normals viewed as complex (no copies)."""
    return rng.standard_normal(2 * size).view(complex) * math.sqrt(0.5)


def _triangular(n: int, strict: np.ndarray, diag: np.ndarray, *, upper: bool) -> np.ndarray:
    """(n, n) triangular matrix with ``strict`` (n(n-1)/2,) below (or above, Fortran-ordered
    when ``upper``) the diagonal ``diag`` (n,)."""
    off, dg = _triangle_offsets(n, upper)
    T = np.zeros(n * n, dtype=complex)
    T[off] = strict
    T[dg] = diag
    return T.reshape((n, n), order="F" if upper else "C")


@functools.lru_cache(maxsize=256)
def _triangle_offsets(n: int, upper: bool) -> tuple[np.ndarray, np.ndarray]:
    """Flat offsets of the strict triangle (upper: Fortran order, i + j n for i < j; lower:
    C order, i n + j for i > j) and of the diagonal of an (n, n) array."""
    i, j = np.triu_indices(n, 1) if upper else np.tril_indices(n, -1)
    off = i + j * n if upper else i * n + j
    return off, np.arange(n) * (n + 1)


def cells_complement_factor(K: int, r: int, c: int, rng: np.random.Generator) -> np.ndarray:
    """R (c, c) with R^H R distributed as the first c cells' block (I - P)[:c, :c] of
    I - P, P the orthogonal projection onto a uniformly random r-dim subspace of C^K:
    R = T_a^H (A + B)^-1/2, A = T_a T_a^H ~ CW_c(K - r, I) (Bartlett), B ~ CW_c(r, I)
    (module doc); for c = 1, R = sqrt(A / (A + B)) ~ sqrt(Beta(K - r, r)). O(c^3 + r c)
    against the K x r QR's O(K r^2)."""
    if c == 0:
        return np.zeros((0, 0), dtype=complex)
    if c == 1:
        return np.sqrt(_beta_or_one(K - r, r, rng)).astype(complex).reshape(1, 1)
    Ta = bartlett_wishart_factor(c, K - r, rng)
    Tb = bartlett_wishart_factor(c, r, rng) if r >= c else complex_normal(rng, (c, r))
    S = Ta @ Ta.conj().T + Tb @ Tb.conj().T
    s, Q = np.linalg.eigh(S)
    return Ta.conj().T @ ((Q / np.sqrt(s)) @ Q.conj().T)


def _beta_or_one(a, b, rng: np.random.Generator) -> np.ndarray:
    """Beta(a, b) draws (broadcast), 1 where b = 0 (nothing projected)."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    out = np.ones(a.shape)
    pos = b > 0
    out[pos] = rng.beta(a[pos], b[pos])
    return out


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


def _low_rank_draws(entries, V, S, echoes, K: int, rank, rng):
    """(SINR with the Beta loss, rank) (Q,) of the low-rank processor for Q cells (module
    doc), in each R_u's eigenbasis. The random draws of all cells are made together."""
    Q, n = V.shape
    if Q == 0:
        return np.zeros(0), np.zeros(0, dtype=int)
    eig = [e.eigen() for e in entries]
    r0 = np.array(
        [min(_cached_rank(e, K) if rank == "auto" else int(rank), n - 2) for e in entries]
    )
    m = n - r0
    c = np.array([E.shape[0] for E in echoes])
    if np.any(K - c < n):
        bad = int(np.argmax(K - c < n))
        raise ValueError(
            f"contaminated_draw: the low-rank law needs K - c >= n (K = {K}, c = {c[bad]}, n = {n})"
        )
    # the complement's Wishart (K - r0 - c echo-free cells; upper Bartlett factors, diagonal
    # Gamma(dof - m + 1 + i)), the contaminated cells' noise, their mixing R (c = 1: a Beta)
    dof = K - r0 - c
    diag = np.sqrt(
        rng.gamma(np.concatenate([dof[q] - m[q] + 1 + np.arange(m[q]) for q in range(Q)]), 1.0)
    )
    strict = _complex_normals(rng, int(np.sum(m * (m - 1) // 2)))
    noise = _complex_normals(rng, int(np.sum(m * c)))
    mix1 = np.ones(Q)
    one = c == 1
    mix1[one] = np.sqrt(_beta_or_one(K - r0[one], r0[one], rng))
    sinr, ranks, kept = np.empty(Q), np.empty(Q, dtype=int), np.empty(Q, dtype=int)
    thr = rank_threshold(n, K)
    od = os_ = on = 0
    for q in range(Q):
        lam, _, Uh = eig[q]
        mq, cq = int(m[q]), int(c[q])
        Rm = mix1[q].reshape(1, 1) if cq == 1 else cells_complement_factor(K, int(r0[q]), cq, rng)
        C = Uh @ np.column_stack([V[q], S[q], (Rm @ echoes[q]).T])  # U^H [v, s, (R E)^T]
        d = np.sqrt(lam[:mq])  # the complement: R_u = diag(lam) there
        Tq = _triangular(mq, strict[os_ : os_ + mq * (mq - 1) // 2], diag[od : od + mq], upper=True)
        Tq *= d[:, None]
        A, info = zlauum(Tq, lower=0, overwrite_c=1)  # upper triangle of T T^H
        if info != 0:
            raise np.linalg.LinAlgError(f"contaminated_draw: zlauum failed (info {info})")
        if cq:
            Y = C[:mq, 2:] + d[:, None] * noise[on : on + mq * cq].reshape(mq, cq)
            A = zherk(1.0, Y, beta=1.0, c=A, lower=0, overwrite_c=1)
        od, os_, on = od + mq, os_ + mq * (mq - 1) // 2, on + mq * cq
        # R_hat = A / K on the complement; its eigenvectors above the rank threshold join
        # the clutter subspace (none when thr K I - A has a Cholesky factor)
        keep, spikes = _complement_spikes(A, K, thr, rank, lam, mq, int(r0[q]))
        r = min(keep + spikes.shape[1], n - 2)
        cw = C[:, 0] * (np.arange(n) < n - keep)
        Vs = spikes[:, : r - keep]
        cw[:mq] -= Vs @ (Vs.conj().T @ cw[:mq])
        sinr[q] = projected_sinr(lam, cw, C[:, 1])
        ranks[q], kept[q] = r, keep
    loss = low_rank_loss_draw(K, kept, rng=rng)  # the subspace's
    return sinr * loss, ranks


def _complement_spikes(A, K: int, thr: float, rank, lam, m: int, r0: int):
    """(clutter eigenvectors kept, (m, k) complement eigenvectors added) for R_hat = A / K
    (upper triangle) of the complement; rank "auto": R_hat's eigenvectors above ``thr``;
    a fixed rank: the r largest of the clutter's and R_hat's top eigenvalues."""
    if rank == "auto":
        B = -A
        B[np.diag_indices(m)] += thr * K
        if zpotrf(B, lower=0, overwrite_a=1, clean=0)[1] == 0:
            return r0, np.zeros((m, 0))  # every eigenvalue below thr (Sylvester's inertia)
        return r0, eigh(A / K, lower=False, subset_by_value=(thr, np.inf), driver="evr")[1]
    if r0 == 0:  # a fixed rank of 0: no projection
        return 0, np.zeros((m, 0))
    mu, V = eigh(A / K, lower=False, subset_by_index=(m - min(r0, m), m - 1), driver="evr")
    vals = np.r_[lam[m:], mu]
    top = np.argsort(vals)[::-1][: int(rank)]
    n_sp = int(np.sum(top >= r0))
    return int(np.sum(top < r0)), V[:, V.shape[1] - n_sp :]


def check_draw(fn: str, detector: str, adaptive: str | None, allowed: tuple[str, ...]) -> None:
    """ValueError naming ``fn`` unless ``detector`` has a shortcut and ``adaptive`` is None
    or one of ``allowed`` (the draws of this module and :mod:`physical.texture`)."""
    if detector not in SHORTCUT_DETECTORS:
        raise ValueError(f"{fn}: unknown detector {detector!r}")
    if adaptive is not None and adaptive not in allowed:
        raise ValueError(f"{fn}: adaptive must be one of {allowed}, got {adaptive!r}")


@dataclass(frozen=True)
class ContaminatedDraws:
    """Q cells under test (:func:`contaminated_draws`): ``statistic``, ``sinr`` (NaN where
    no weights were modelled) and ``rank``, each (Q,)."""

    statistic: np.ndarray
    sinr: np.ndarray
    rank: np.ndarray


def contaminated_draws(
    entries,
    *,
    detector: str,
    adaptive: str | None,
    steering: np.ndarray,
    echo: np.ndarray,
    mean_signal: np.ndarray,
    training_echoes,
    K: int,
    rank,
    fluctuation,
    rng: np.random.Generator,
) -> ContaminatedDraws:
    """:func:`contaminated_draw` for Q cells at once (their random draws made together):
    entries (Q,) cached R_u; steering, echo, mean_signal (Q, n); training_echoes Q arrays
    (c_q, n); fluctuation (Q,)."""
    check_draw("contaminated_draw", detector, adaptive, CONTAMINATED_ADAPTIVE)
    V = np.atleast_2d(np.asarray(steering, dtype=complex))
    Q, n = V.shape
    X, S = (np.asarray(a, dtype=complex).reshape(Q, n) for a in (echo, mean_signal))
    E = [np.asarray(e, dtype=complex).reshape(-1, n) for e in training_echoes]
    g = np.broadcast_to(np.asarray(fluctuation, dtype=float), (Q,))
    if len(entries) != Q or len(E) != Q:
        raise ValueError(
            f"contaminated_draw: {len(entries)} entries, {len(E)} echo sets for {Q} cells"
        )
    stat, sinr, rk = np.empty(Q), np.full(Q, math.nan), np.zeros(Q, dtype=int)
    if detector != "lr-anmf" or adaptive == "smi":
        for q in range(Q):
            c = E[q].shape[0]
            if K - c < n:
                raise ValueError(
                    f"contaminated_draw: SMI needs K - c >= n (K = {K}, c = {c}, n = {n})"
                )
            W = solve_triangular(
                entries[q].cholesky,
                np.column_stack([V[q], X[q], S[q], E[q].T]),
                lower=True,
                check_finite=False,
            )
            x = W[:, 1] + complex_normal(rng, (n,))
            Y = W[:, 3:] + complex_normal(rng, (n, c))
            qvx, qvv, qxx, sinr_smi = _smi_forms(W[:, 0], x, W[:, 2], Y, K, rng)
            num = float(np.abs(qvx) ** 2)
            if detector == "kelly":
                stat[q] = num / (qvv * (1.0 + qxx))
            elif detector == "anmf":
                stat[q] = num / (qvv * qxx)
            elif detector == "amf":
                stat[q] = K * num / qvv
            if adaptive == "smi":
                sinr[q] = sinr_smi
    if detector == "lr-anmf" or adaptive == "low-rank":
        lr_sinr, lr_rank = _low_rank_draws(list(entries), V, S, E, K, rank, rng)
        rk = lr_rank
        if detector == "lr-anmf":
            stat = detector_statistic_draw("lr-anmf", lr_sinr * g, n=n, K=K, rng=rng, rank=rk)
        if adaptive == "low-rank":
            sinr = lr_sinr
    return ContaminatedDraws(stat, sinr, rk)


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
    model (loaded SMI). One cell of :func:`contaminated_draws`."""
    n = np.asarray(steering).size
    d = contaminated_draws(
        [entry],
        detector=detector,
        adaptive=adaptive,
        steering=np.reshape(steering, (1, n)),
        echo=np.reshape(echo, (1, n)),
        mean_signal=np.reshape(mean_signal, (1, n)),
        training_echoes=[training_echoes],
        K=K,
        rank=rank,
        fluctuation=[fluctuation],
        rng=rng,
    )
    return ContaminatedDraw(float(d.statistic[0]), float(d.sinr[0]), int(d.rank[0]))
