"""The kernel floor of the STAP fast path (used by ``bench_stap.py``).

Definition. The floor of one fast-path run is the time of *the BLAS/LAPACK calls that run
makes, alone*: the same calls, with the same shapes, in the same order, through the same
numpy/scipy entry points, on operands prepared beforehand, with nothing else between them
(no elementwise numpy, no index work, no Python control flow). The calls are recorded
from the run itself (:func:`record`, wrapping the fast loop's steps) and replayed by
:func:`replay`. Per step of :mod:`physical._loops` ``fast_loop``, they are:

* SMI, per chunk of L bins with c common cells and u extra cells (e per bin, the union of
  size u): ``zherk`` (S_C, n x c), ``zpotrf`` (n), one triangular solve of L + D + u
  right-hand sides, the Grams [Me, 0]^H [Me, 0 | Mx | Mv] ((u+1) x n x (u+1+L+D)), the
  batched Cholesky of the L cores (e x e), and L ``ztrsm`` (e x (1 + D));
* S at a chunk start: S_C + Z_e Z_e^H (n x e x n; ``zherk`` n x K without the SMI path's S_C)
  and S V^T (n x n x D);
* S between bins: ``zgemm`` S += A c A^H (n x a x n) and S V^T += (A c)(A^H V^T);
* a tracking step with rank r, a cells, k blocks, r' Ritz vectors kept: U^H A (r x n x a),
  the first block's CGS2 (2 x [Q^H W, W - Q C] on r columns) and Householder QR (``zgeqrf``,
  ``zungqr``, n x a); per block S K_j (n x n x a), [U, K_0..K_j]^H W (hi x n x a), and for
  all but the last W - Q C (n x hi x a), the Gram W^H W (a x n x a), ``zpotrf`` (a x a) and
  ``ztrsm`` (n x a); the eigenproblem of H (m = r + a k): ``zhetrd``, ``dsterf``,
  ``dstein`` (r' vectors), ``zunmqr`` (m x r'); the Ritz vectors Q Y (n x m x r');
* the residual check: U g (n x r x 4), S [U g, P v_bad] (n x n x (4 + n_bad)), U (Theta g);
* the statistics: U^H [V^T, x, S V^T] (r x n x (2D + 1)), V^* x (D x n), P v_bad
  (n x r x n_bad), and S P v_bad after a full eigendecomposition;
* a full eigendecomposition: ``zhetrd`` + ``dsterf`` + ``dstein`` + ``zunmqr`` (n, r'
  vectors).

The eigenproblems are replayed on the run's own matrices (the tridiagonal solvers' cost
depends on the spectrum): S of the first bin under test, and the Rayleigh-Ritz H of a real
tracking step there (the leading (r + a k) block of a deep block Lanczos H is the H of k
blocks). What the floor leaves out is what a compiled driver could remove: the elementwise
numpy, the small index and bookkeeping work and the Python between the calls.
"""

from __future__ import annotations

import contextlib

import numpy as np
from scipy.linalg import solve_triangular
from scipy.linalg.blas import zgemm, zherk, ztrsm
from scipy.linalg.lapack import dstein, dsterf, zgeqrf, zhetrd, zpotrf, zungqr, zunmqr

from physical import _fast, _loops


@contextlib.contextmanager
def record(events: list):
    """Wrap the fast loop's steps; append one event (a tuple) per step to ``events``."""
    orig = {k: getattr(_loops, k) for k in ("smi_chunk", "track_subspace", "subspace_residual",
                                            "_full_subspace", "_training_sum", "_add_cells",
                                            "_lr_forms")}  # fmt: skip

    def smi_chunk(data, windows, xs, Vs, v_index, **kw):
        out = orig["smi_chunk"](data, windows, xs, Vs, v_index, **kw)
        if out is not None:
            extras = [np.setdiff1d(w, out.common) for w in windows]
            union = np.unique(np.concatenate(extras)).size
            events.append(("smi", out.common.size, len(windows), Vs.shape[0] * Vs.shape[1],
                           union, max(x.size for x in extras), Vs.shape[1]))  # fmt: skip
        return out

    def track_subspace(S, U, theta, A, c, *, blocks, rank, K):
        out = orig["track_subspace"](S, U, theta, A, c, blocks=blocks, rank=rank, K=K)
        n, r = U.shape
        k = min(blocks, (n - r) // A.shape[1] - 1)
        if k >= 1:
            rr = out.U.shape[1] if out.U is not None else 0
            events.append(("track", r, A.shape[1], k, rr))
        return out

    def subspace_residual(S, U, theta, lam_next, *, extra=None):
        events.append(("residual", U.shape[1], 0 if extra is None else extra.shape[1]))
        return orig["subspace_residual"](S, U, theta, lam_next, extra=extra)

    def _full_subspace(S, proc):
        out = orig["_full_subspace"](S, proc)
        events.append(("eigh", out.U.shape[1]))
        return out

    def _training_sum(cb, proc, win, base):
        e = win.size if base is None else int(np.sum(~np.isin(win, base.common)))
        events.append(("sum", e, base is None))
        return orig["_training_sum"](cb, proc, win, base)

    def _add_cells(S, SV, change, V):
        events.append(("update", change.A.shape[1], SV is not None))
        return orig["_add_cells"](S, SV, change, V)

    def _lr_forms(sub, look):
        out = orig["_lr_forms"](sub, look)
        events.append(("forms", sub.U.shape[1], look.V.shape[0], out.bad.size))
        return out

    wrapped = dict(smi_chunk=smi_chunk, track_subspace=track_subspace,
                   subspace_residual=subspace_residual, _full_subspace=_full_subspace,
                   _training_sum=_training_sum, _add_cells=_add_cells,
                   _lr_forms=_lr_forms)  # fmt: skip
    for k, f in wrapped.items():
        setattr(_loops, k, f)
    try:
        yield events
    finally:
        for k, f in orig.items():
            setattr(_loops, k, f)


class Operands:
    """Operands for the replay, from the run's data: S (n, n) of the first bin under test,
    its leading eigenvectors U, a Lanczos basis Q and Rayleigh-Ritz H of ``kmax`` blocks
    for the change to the second bin, the steering vectors V (D, n), cells Z."""

    def __init__(self, data, windows, bins, V, *, K, kmax, rmax):
        self.n = n = data.shape[1]
        Z = data[windows[0]]
        S = Z.T @ Z.conj()
        self.S = 0.5 * (S + S.conj().T)
        lam, E = np.linalg.eigh(self.S)
        self.E = np.ascontiguousarray(E[:, ::-1])
        self.theta = lam[::-1]
        add = np.setdiff1d(windows[1], windows[0])
        rem = np.setdiff1d(windows[0], windows[1])
        self.A = np.concatenate([data[add], data[rem]]).T
        self.c = np.concatenate([np.ones(add.size), -np.ones(rem.size)])
        self.data, self.V, self.x = data, V, data[bins[0]]
        self.SV = self.S @ V.T
        self.VT = np.ascontiguousarray(V.T)
        self.Sf = np.asfortranarray(self.S)  # target of the in-place S update
        self.look = np.concatenate([self.VT, self.x[:, None], self.SV], axis=1)
        self.g = np.ones((n, max(4, V.shape[0])), complex)
        self.kmax, self.rmax = kmax, rmax
        self._lz, self._cut = {}, {}

    def lanczos(self, r, k):
        """(Q (n, m), Q^H, H lower (m, m)), m = r + a k, of a real tracking step at rank r."""
        if r not in self._lz:
            S1 = self.S + (self.A * self.c) @ self.A.conj().T
            self._lz[r] = _fast._lanczos(S1, self.E[:, :r], self.theta[:r], self.A, self.c,
                                         blocks=self.kmax)  # fmt: skip
        if (r, k) not in self._cut:
            Q, H = self._lz[r]
            m = r + self.A.shape[1] * k
            Qm = np.asfortranarray(Q[:, :m])
            self._cut[r, k] = Qm, Qm.conj().T.copy(), np.asfortranarray(H[:m, :m])
        return self._cut[r, k]


def _eig(Hl, rr):
    """zhetrd + dsterf + dstein (rr vectors) + zunmqr on rr vectors (the fast path's
    _eigh_top, calls only)."""
    m = Hl.shape[0]
    qr, d, e, tau, _ = zhetrd(Hl, lower=1, lwork=32 * m, overwrite_a=1)
    w, _ = dsterf(d, e)
    if not rr:
        return np.zeros((m, 0), complex)
    one = np.ones(m, dtype=np.int32)
    split = np.zeros(m, dtype=np.int32)
    split[0] = m
    z, _ = dstein(d, e, w[m - rr :], one, split)
    Y = np.asfortranarray(z, dtype=complex)
    if rr:
        Y[1:], _, _ = zunmqr("L", "N", qr[1:, :-1], tau, Y[1:], lwork=32 * rr)
    return Y


def replay(events, ops: Operands) -> None:
    """Issue the recorded BLAS/LAPACK calls (module doc) on the prepared operands."""
    S, V, VT, data, x = ops.S, ops.V, ops.VT, ops.data, ops.x
    prev = None
    for ev in events:
        kind = ev[0]
        if kind == "smi":
            _, c, L, uD, u, e, Dd = ev
            Sc = zherk(1.0, data[:c].T, lower=1)
            Lc, _ = zpotrf(Sc, lower=1, clean=1)
            M = solve_triangular(Lc, data[: L + uD + u].T, lower=True, check_finite=False)
            Mez = M[:, : u + 1]
            Mez.conj().T @ Mez, Mez.conj().T @ M[:, u + 1 : u + 1 + L]
            Mez.conj().T @ M[:, :uD]
            if e:
                G = np.broadcast_to(np.eye(e) * 3.0 + 0j, (L, e, e))
                Lb = np.linalg.cholesky(G)
                rhs = np.ones((e, 1 + Dd), complex)
                for i in range(L):
                    ztrsm(1.0, Lb[i], rhs, lower=1)
        elif kind == "sum":
            Ze = data[: ev[1]]
            if ev[2]:  # from scratch: zherk (the lower triangle)
                zherk(1.0, Ze.T, lower=1)
            else:
                Ze.T @ Ze.conj()
            S @ VT
        elif kind == "update":
            A = ops.A[:, : ev[1]]
            Ac = A.conj()
            zgemm(1.0, Ac, Ac, beta=1.0, c=ops.Sf, trans_b=2, overwrite_c=1)
            if ev[2]:
                A @ (Ac.T @ VT)
        elif kind == "track":
            _, r, a, k, rr = ev
            Q, Qh, Hl = ops.lanczos(r, k)
            A = ops.A[:, :a]
            Qh[:r] @ A
            W = A - Q[:, :r] @ (Qh[:r] @ A)
            W = W - Q[:, :r] @ (Qh[:r] @ W)
            qr, tau, _, _ = zgeqrf(W)
            zungqr(qr, tau)
            for j in range(k):
                lo, hi = r + a * j, r + a * (j + 1)
                W = S @ Q[:, lo:hi]
                C = Qh[:hi] @ W
                if j + 1 < k:
                    W -= Q[:, :hi] @ C
                    G = W.conj().T @ W
                    R, _ = zpotrf(G, lower=0, clean=1, overwrite_a=1)
                    ztrsm(1.0, R, W, side=1, lower=0, overwrite_b=1)
            if rr:
                Y = _eig(Hl.copy(order="F"), rr)
                Q @ Y
        elif kind == "residual":
            _, r, ne = ev
            g = ops.g[:r, :4]
            ops.E[:, :r] @ g
            S @ ops.look[:, : 4 + ne]  # n x (4 + n_bad) columns, as U g and P v_bad
            ops.E[:, :r] @ g
        elif kind == "forms":
            _, r, Dd, nb = ev
            U = ops.E[:, :r]
            U.conj().T @ ops.look
            V.conj() @ x
            if nb:
                Wb = U @ ops.g[:r, :nb]
                if prev == "eigh":
                    S @ Wb
        elif kind == "eigh":
            _eig(np.array(S.T, order="F"), ev[1])
        prev = kind
