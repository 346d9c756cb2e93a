"""The two loops of :func:`physical.process_cpi` over the bins under test, and their types.

What one call carries, in small frozen types instead of long argument lists:
:class:`Processor` (N, M, K, load, detectors, rank), :class:`FastSettings` (the fast path's
tolerances and sizes), :class:`CPIBins` (the data, the bins under test, their training
windows and looks), :class:`Maps` (the output rows, filled bin by bin) and :class:`Counts`
(what the loop spent). :func:`plain_loop` and :func:`fast_loop` (module doc of
:mod:`physical.process`; the algebra in :mod:`physical._fast`) fill the same maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.linalg.blas import zgemm, zherk

from ._fast import SMIChunk, _eigh_top, noise_edge, smi_chunk, subspace_residual, track_subspace
from .adaptive import estimate_rank
from .steering import steering_vector

PROCESS_DETECTORS = ("anmf", "amf", "kelly", "lr-anmf")


@dataclass(frozen=True)
class Processor:
    """The adaptive processor: N elements, M pulses, K training cells, diagonal load
    (R_hat + loading I, in noise powers), detectors (a subset of PROCESS_DETECTORS) and the
    LR-ANMF rank (an int in [0, NM - 2] or "auto"). Errors name ``process_cpi``."""

    n_elements: int
    n_pulses: int
    training_cells: int
    loading: float
    detectors: tuple[str, ...]
    rank: int | str

    def __post_init__(self) -> None:
        n, K, dets = self.n, self.training_cells, self.detectors
        loading, rank = self.loading, self.rank
        for d in dets:
            if d not in PROCESS_DETECTORS:
                raise ValueError(
                    f"process_cpi: unknown detector {d!r}; expected {PROCESS_DETECTORS}"
                )
        if K < n and loading == 0 and self.want_smi:
            raise ValueError(
                f"process_cpi: K = {K} training cells < NM = {n} without loading makes R_hat "
                f"singular for {dets}; add loading or use only lr-anmf"
            )
        if not (loading >= 0 and math.isfinite(loading)):
            raise ValueError(f"process_cpi: loading must be >= 0, got {loading!r}")
        if isinstance(rank, str):
            if rank != "auto":
                raise ValueError(f"process_cpi: rank must be an int or 'auto', got {rank!r}")
        elif not 0 <= int(rank) <= n - 2:
            raise ValueError(
                f"process_cpi: rank must lie in [0, NM-2] = [0, {n - 2}], got {rank!r}"
            )

    @property
    def n(self) -> int:
        """NM, the snapshot length."""
        return self.n_elements * self.n_pulses

    @property
    def want_smi(self) -> bool:
        """Whether an SMI detector (ANMF, AMF, Kelly) is asked for."""
        return any(d != "lr-anmf" for d in self.detectors)

    @property
    def want_lr(self) -> bool:
        return "lr-anmf" in self.detectors

    @cached_property
    def noise_edge_of_S(self) -> float:
        """K times the Marchenko-Pastur upper edge of R_hat's noise eigenvalues: the floor of
        the (r+1)-th eigenvalue of S in the residual check."""
        return self.training_cells * noise_edge(self.training_cells, self.n)


@dataclass(frozen=True)
class FastSettings:
    """The fast path's settings (module doc of :mod:`physical.process`): subspace_tol
    (angle bound, radians), krylov_blocks, refresh (bins; 0: no tracking, a full
    eigendecomposition per bin), chunk (bins), max_change (cells)."""

    subspace_tol: float
    krylov_blocks: int
    refresh: int
    chunk: int
    max_change: int

    def __post_init__(self) -> None:
        for name in ("krylov_blocks", "refresh", "chunk", "max_change"):
            val, low = getattr(self, name), 0 if name == "refresh" else 1
            if int(val) != val or val < low:
                raise ValueError(f"process_cpi: {name} must be an integer >= {low}, got {val!r}")
        if not self.subspace_tol > 0:
            raise ValueError(f"process_cpi: subspace_tol must be > 0, got {self.subspace_tol!r}")


@dataclass(frozen=True, eq=False)
class CPIBins:
    """The CPI and where to look: data (B, NM) complex, pulse-major; bins (B_t,) under test;
    windows : B_t arrays (K,) of their training cells; spatial_freq (B,) look vartheta of
    every bin; dopplers (D,) hypotheses (cycles/pulse)."""

    data: np.ndarray
    bins: np.ndarray
    windows: tuple[np.ndarray, ...]
    spatial_freq: np.ndarray
    dopplers: np.ndarray


@dataclass(frozen=True, eq=False)
class Maps:
    """The loops' output, filled in place row by row (row i = bins[i]): statistics[det] and
    sinr[det] (B_t, D) (the estimated output SINR, linear), ranks (B_t,) LR-ANMF ranks."""

    statistics: dict[str, np.ndarray]
    sinr: dict[str, np.ndarray]
    ranks: np.ndarray
    subspaces: list | None = None  # row i: the LR-ANMF's U (n, r), when kept

    @classmethod
    def empty(
        cls, detectors: tuple[str, ...], n_bins: int, n_dopplers: int, *, keep: bool = False
    ) -> Maps:
        return cls(
            statistics={d: np.empty((n_bins, n_dopplers)) for d in detectors},
            sinr={d: np.empty((n_bins, n_dopplers)) for d in detectors},
            ranks=np.zeros(n_bins, dtype=int),
            subspaces=[None] * n_bins if keep else None,
        )

    def put_smi(self, i, qvx: np.ndarray, qvv: np.ndarray, qxx, K: int) -> None:
        """Row(s) i (an int, or an index array with qvx, qvv (L, D) and qxx (L, 1)) of the
        SMI detectors from the quadratic forms of R_hat^{-1}: AMF
        |v^H R^-1 x|^2 / v^H R^-1 v, ANMF = AMF / x^H R^-1 x, Kelly = AMF / (K + x^H R^-1 x);
        SINR estimate max(AMF - 1, 0)."""
        amf = np.abs(qvx) ** 2 / qvv
        st = self.statistics
        if "amf" in st:
            st["amf"][i] = amf
        if "anmf" in st:
            st["anmf"][i] = amf / qxx
        if "kelly" in st:
            st["kelly"][i] = amf / (K + qxx)
        for d in st:
            if d != "lr-anmf":
                self.sinr[d][i] = np.maximum(amf - 1.0, 0.0)

    def put_lr(self, i: int, lr: np.ndarray, vx: np.ndarray, wRw: np.ndarray, U) -> None:
        """Row i of the LR-ANMF: statistics lr (D,), SINR estimate |w^H x|^2 / (w^H R_hat w)
        - 1 clipped at 0 (w = P v, so w^H x = v^H P x = vx), the subspace U (n, r) used
        (kept when asked) and its rank."""
        self.statistics["lr-anmf"][i] = lr
        self.sinr["lr-anmf"][i] = np.maximum(np.abs(vx) ** 2 / wRw - 1.0, 0.0)
        self.ranks[i] = U.shape[1]
        if self.subspaces is not None:
            self.subspaces[i] = U


@dataclass(frozen=True)
class Counts:
    """What a loop spent: fallbacks (failed residual checks), refactorisations (Cholesky
    factorisations) and eigendecompositions (full NM x NM eigh)."""

    fallbacks: int = 0
    refactorisations: int = 0
    eigendecompositions: int = 0


# --- plain loop ---------------------------------------------------------------------------


def plain_loop(cb: CPIBins, proc: Processor, maps: Maps) -> Counts:
    """What a competent user writes: per bin, R_hat from its K cells, a Cholesky solve for
    the SMI detectors and a full eigh for the LR-ANMF, statistics vectorised over D."""
    n, K = proc.n, proc.training_cells
    for i, b in enumerate(cb.bins):
        x = cb.data[b]
        V = steering_vector(cb.spatial_freq[b], cb.dopplers, n_elements=proc.n_elements,
                            n_pulses=proc.n_pulses)  # (D, n)  # fmt: skip
        Z = cb.data[cb.windows[i]]
        S = Z.T @ Z.conj() + K * proc.loading * np.eye(n)
        R_hat = 0.5 * (S + S.conj().T) / K
        if proc.want_smi:
            _plain_smi(x, V, R_hat, maps, i, K)
        if proc.want_lr:
            _plain_lr(x, V, R_hat, maps, i, proc)
    per_bin = cb.bins.size
    return Counts(refactorisations=per_bin if proc.want_smi else 0,
                  eigendecompositions=per_bin if proc.want_lr else 0)  # fmt: skip


def _plain_smi(x, V, R_hat, maps: Maps, i: int, K: int) -> None:
    """x^H R^-1 x, V^H R^-1 x, v^H R^-1 v by one Cholesky solve of R_hat y = [x, V^T]."""
    rhs = np.concatenate([x[:, None], V.T], axis=1)
    Y = cho_solve(cho_factor(R_hat, lower=True), rhs)
    qvx = V.conj() @ Y[:, 0]
    qvv = np.real(np.einsum("di,id->d", V.conj(), Y[:, 1:]))
    qxx = float(np.real(np.vdot(x, Y[:, 0])))
    maps.put_smi(i, qvx, qvv, qxx, K)


def _plain_lr(x, V, R_hat, maps: Maps, i: int, proc: Processor) -> None:
    """LR-ANMF with P = I - U U^H, U the r leading eigenvectors of a full eigh of R_hat."""
    n, K = proc.n, proc.training_cells
    lam, E = np.linalg.eigh(R_hat)
    r = min(estimate_rank(lam, K=K), n - 2) if proc.rank == "auto" else int(proc.rank)
    U = E[:, n - r :][:, ::-1]
    ux = U.conj().T @ x
    uv = V @ U.conj()  # (D, r) rows (U^H v)^T
    vx = V.conj() @ x - uv.conj() @ ux
    vv = np.sum(np.abs(V) ** 2, axis=1) - np.sum(np.abs(uv) ** 2, axis=1)
    xx = np.real(np.vdot(x, x)) - np.sum(np.abs(ux) ** 2)
    W = V - uv @ U.T  # rows w_d = P v_d
    wRw = np.real(np.sum((W.conj() @ R_hat) * W, axis=1))
    maps.put_lr(i, np.abs(vx) ** 2 / (vv * xx), vx, wRw, U)


# --- fast loop ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Subspace:
    """Clutter subspace of S (not S/K): U (n, r) orthonormal, theta (r,) its eigen/Ritz
    values descending, lam_next the (r+1)-th, floored at the noise edge K * MP edge."""

    U: np.ndarray
    theta: np.ndarray
    lam_next: float


@dataclass(frozen=True, eq=False)
class _Change:
    """Cells that differ between consecutive windows: S' = S + A diag(c) A^H, A (n, a) the
    cells entering then leaving, c (a,) +1 / -1."""

    A: np.ndarray
    c: np.ndarray


@dataclass(frozen=True, eq=False)
class _Look:
    """One bin under test as the LR-ANMF sees it: x (n,) its snapshot, V (D, n) steering
    vectors, SV (n, D) = S V^T for the bin's S."""

    x: np.ndarray
    V: np.ndarray
    SV: np.ndarray


@dataclass(frozen=True, eq=False)
class _LRForms:
    """LR-ANMF quantities of one bin for a subspace of S (:func:`_lr_forms`): lr (D,)
    statistics, vx (D,) v^H P x, wSw (D,) w^H S w for w = P v by the expansion (wrong where
    it cancels), bad (nb,) those Dopplers, Wb (n, nb) their columns P v (None if nb = 0)."""

    lr: np.ndarray
    vx: np.ndarray
    wSw: np.ndarray
    bad: np.ndarray
    Wb: np.ndarray | None

    def wRw(self, SWb: np.ndarray | None, K: int) -> np.ndarray:
        """w^H R_hat w (D,), with the ``bad`` entries formed directly from SWb = S @ Wb."""
        wSw = self.wSw
        if self.bad.size:
            wSw[self.bad] = np.real(np.sum(self.Wb.conj() * SWb, axis=0))
        return wSw / K


@dataclass(frozen=True, eq=False)
class _Attempt:
    """One try at tracking the subspace to the next bin (:func:`_try_track`): nblk the
    adapted Krylov depth; failed when the step was made and refused (rank left the tracked
    range, or residual above tolerance); accepted when ``sub`` is set, with its forms and
    SWb = S @ forms.Wb (None when no Doppler needs it)."""

    nblk: int
    failed: bool
    sub: _Subspace | None = None
    forms: _LRForms | None = None
    SWb: np.ndarray | None = None


def fast_loop(cb: CPIBins, proc: Processor, fs: FastSettings, maps: Maps) -> Counts:
    """Chunked SMI by Woodbury from the chunk's common cells, and the LR-ANMF subspace
    tracked by Krylov-enriched Rayleigh-Ritz with a residual check (see physical._fast)."""
    K, th = proc.training_cells, cb.spatial_freq
    sub = SV = sv_th = S = None
    nblk = fs.krylov_blocks  # Krylov depth, adapted between krylov_blocks and 3 krylov_blocks
    since = 0  # bins since the last full eigendecomposition
    mark = np.zeros(cb.data.shape[0], dtype=bool)
    fallbacks = refactorisations = eigendecompositions = 0
    for c0 in range(0, cb.bins.size, fs.chunk):
        pos = np.arange(c0, min(c0 + fs.chunk, cb.bins.size))
        ths, v_index = np.unique(th[cb.bins[pos]], return_inverse=True)
        v_index = v_index.ravel()
        Vs = steering_vector(ths[:, None], cb.dopplers[None, :], n_elements=proc.n_elements,
                             n_pulses=proc.n_pulses)  # (u, D, n)  # fmt: skip
        base = None
        if proc.want_smi:
            pieces = _smi_pieces(cb, proc, pos, Vs, v_index, max_extra=2 * fs.chunk)
            for part, ch in pieces:
                maps.put_smi(part, ch.qvx, ch.qvv, ch.qxx[:, None], K)
            refactorisations += len(pieces)
            base = pieces[0][1] if len(pieces) == 1 else None  # the chunk processed whole
        if not proc.want_lr:
            continue
        for i in pos:
            x, V, win = cb.data[cb.bins[i]], Vs[v_index[i - c0]], cb.windows[i]
            change = None
            if i > 0 and sub is not None:
                change = _window_change(cb, i, mark, fs.max_change)
            if i == c0 or change is None:  # re-sum S at every chunk start (no drift)
                S = _training_sum(cb, proc, win, base)
                SV, sv_th = None, None
            else:
                _add_cells(S, SV, change, V)
            if SV is None or sv_th != th[cb.bins[i]]:
                SV, sv_th = S @ V.T, th[cb.bins[i]]
            look = _Look(x, V, SV)
            att = None
            if change is not None and since < fs.refresh and sub is not None:
                att = _try_track(S, sub, change, look, nblk=nblk, proc=proc, fs=fs)
                nblk, fallbacks = att.nblk, fallbacks + att.failed
            if att is not None and att.sub is not None:
                sub, forms, SWb = att.sub, att.forms, att.SWb
                since += 1
            else:
                sub = _full_subspace(S, proc)
                eigendecompositions += 1
                since = 0
                forms = _lr_forms(sub, look)
                SWb = S @ forms.Wb if forms.Wb is not None else None
            maps.put_lr(i, forms.lr, forms.vx, forms.wRw(SWb, K), sub.U)
    return Counts(fallbacks, refactorisations, eigendecompositions)


def _smi_pieces(cb: CPIBins, proc: Processor, pos, Vs, v_index, *, max_extra):
    """SMI quadratic forms of the bins at positions ``pos``: [(positions, SMIChunk)], one
    piece when the chunk went whole, else the halves (down to single bins, whose common
    cells are their whole window) that :func:`physical._fast.smi_chunk` accepted."""
    ch = smi_chunk(cb.data, [cb.windows[i] for i in pos], cb.data[cb.bins[pos]], Vs, v_index,
                   K=proc.training_cells, loading=proc.loading, max_extra=max_extra)  # fmt: skip
    if ch is not None:
        return [(pos, ch)]
    if pos.size == 1:
        raise np.linalg.LinAlgError(f"process_cpi: R_hat of bin {cb.bins[pos[0]]} is singular")
    h = pos.size // 2
    return (_smi_pieces(cb, proc, pos[:h], Vs, v_index[:h], max_extra=max_extra)
            + _smi_pieces(cb, proc, pos[h:], Vs, v_index[h:], max_extra=max_extra))  # fmt: skip


def _window_change(cb: CPIBins, i: int, mark: np.ndarray, max_change: int) -> _Change | None:
    """The cells entering and leaving from window i - 1 to window i, or None when none or
    more than ``max_change`` change. ``mark`` (B,) all False: scratch, left all False."""
    prev, win = cb.windows[i - 1], cb.windows[i]
    mark[prev] = True
    add = win[~mark[win]]
    mark[prev] = False
    mark[win] = True
    rem = prev[~mark[prev]]
    mark[win] = False
    if 0 < add.size + rem.size <= max_change:
        return _Change(np.concatenate([cb.data[add], cb.data[rem]]).T,
                       np.concatenate([np.ones(add.size), -np.ones(rem.size)]))  # fmt: skip
    return None


def _training_sum(cb: CPIBins, proc: Processor, win, base: SMIChunk | None) -> np.ndarray:
    """S = sum over the window's cells of z z^H (+ K * loading I), Hermitian by
    construction: S_C of the chunk's common cells plus this bin's others when the SMI path
    has it, else from scratch."""
    if base is not None:
        Ze = cb.data[win[~np.isin(win, base.common, assume_unique=True)]]
        S = base.S_C + Ze.T @ Ze.conj()
        return 0.5 * (S + S.conj().T)
    # Z^T conj(Z) by zherk (lower triangle, half a general product's flops), the upper
    # triangle its conjugate: Hermitian by construction
    Sl = zherk(1.0, cb.data[win].T, lower=1)
    S = np.add(Sl, np.tril(Sl, -1).conj().T, order="C")  # C-ordered: _add_cells needs S.T F
    if proc.loading:
        S[np.diag_indices(proc.n)] += proc.training_cells * proc.loading
    return S


def _add_cells(S: np.ndarray, SV: np.ndarray | None, change: _Change, V: np.ndarray) -> None:
    """S += A diag(c) A^H in place (BLAS on the F-ordered view S^T = conj(S)), and SV = S V^T
    kept up to date with it when set."""
    A, c = change.A, change.c
    Ac = A.conj()
    zgemm(1.0, Ac * c, Ac, beta=1.0, c=S.T, trans_b=2, overwrite_c=1)
    if SV is not None:
        SV += (A * c) @ (Ac.T @ V.T)


def _try_track(S, sub: _Subspace, change: _Change, look: _Look, *, nblk: int,
               proc: Processor, fs: FastSettings) -> _Attempt:  # fmt: skip
    """Track ``sub`` to the updated S (:func:`physical._fast.track_subspace`) and accept it
    when the residual check passes; the Krylov depth adapts to the residual either way."""
    step = track_subspace(S, sub.U, sub.theta, change.A, change.c, blocks=nblk,
                          rank=proc.rank, K=proc.training_cells)  # fmt: skip
    if step.outcome != "tracked":  # no room for a Krylov block: a full eigh is cheap
        return _Attempt(nblk, failed=step.outcome == "rank-left")
    cand = _Subspace(step.U, step.theta, max(step.lam_next, proc.noise_edge_of_S))
    forms = _lr_forms(cand, look)
    # one product with S for the residual probes and the columns P v whose w^H S w is
    # formed directly
    res = subspace_residual(S, cand.U, cand.theta, cand.lam_next, extra=forms.Wb)
    # adapt the depth to the gap: one block ~ a decade at theta_r / lambda_{r+1} ~ 3, fewer
    # decades as the gap closes
    tol = fs.subspace_tol
    if res.estimate > 0.5 * tol:
        nblk = min(nblk + 1, 3 * fs.krylov_blocks)
    elif res.estimate < 0.01 * tol:
        nblk = max(nblk - 1, fs.krylov_blocks)
    if not res.estimate < tol:
        return _Attempt(nblk, failed=True)
    return _Attempt(nblk, False, cand, forms, res.S_extra)


def _full_subspace(S: np.ndarray, proc: Processor) -> _Subspace:
    """The clutter subspace of S from a full eigendecomposition (rank by lr_rank): all
    eigenvalues, and only the r leading eigenvectors back-transformed
    (:func:`physical._fast._eigh_top`; 1.3-1.8x cheaper than numpy's eigh at NM = 256)."""
    n = proc.n
    # S.T = conj(S) is S's F-ordered view: its lower triangle is S's upper one conjugated,
    # i.e. S's lower one (Hermitian); copied, as the eigensolver overwrites it
    ev, Y = _eigh_top(np.array(S.T, order="F"), rank=proc.rank, K=proc.training_cells, n=n,
                      keep=n - 2)  # fmt: skip
    r = Y.shape[1]
    # eigenvectors of conj(S) are the conjugates of S's
    return _Subspace(Y.conj(), ev[:r].copy(), max(ev[r], proc.noise_edge_of_S))


def _lr_forms(sub: _Subspace, look: _Look) -> _LRForms:
    """LR-ANMF statistics (D,), v^H P x (D,), w^H S w (D,) for w = P v by w^H S w = v^H S v
    - 2 Re(uv^H U^H S v) + uv^H theta uv (uv = U^H v; U^H S U = theta for Ritz vectors;
    SV = S V^T kept up to date with S), and the Dopplers ``bad`` (with their columns P v)
    where that cancels by more than 1e4 (v near the clutter ridge)."""
    U, theta, V, x, SV = sub.U, sub.theta, look.V, look.x, look.SV
    D = V.shape[0]
    P = U.conj().T @ np.concatenate([V.T, x[:, None], SV], axis=1)  # (r, 2D + 1)
    uv, ux, uSv = P[:, :D], P[:, D], P[:, D + 1 :]
    vx = V.conj() @ x - uv.T.conj() @ ux
    vv = np.sum(np.abs(V) ** 2, axis=1) - np.sum(np.abs(uv) ** 2, axis=0)
    xx = np.real(np.vdot(x, x)) - np.sum(np.abs(ux) ** 2)
    lr = np.abs(vx) ** 2 / (vv * xx)
    vSv = np.real(np.sum(V.conj() * SV.T, axis=1))
    wSw = (vSv - 2.0 * np.real(np.sum(uv.conj() * uSv, axis=0))
           + np.sum(theta[:, None] * np.abs(uv) ** 2, axis=0))  # fmt: skip
    bad = np.nonzero(vSv > 1e4 * np.abs(wSw))[0]
    Wb = V[bad].T - U @ uv[:, bad] if bad.size else None
    return _LRForms(lr, vx, wSw, bad, Wb)
