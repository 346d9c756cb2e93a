r"""EM for (mu, P) with the adversary's state confusion estimated jointly (issue 19, item 3).

The hidden y_k = (x_k, u_k) follows A(theta) = mu(u'|j) P_ij(u) (eq:AugTrans) and emits
o_k = (x~_k, u~_k) with B[(i,u), (i',u~)] = Cs[i, i'] Ca[u, u~] (the Kronecker structure of
:class:`adversary.Confusion`; Ca may have more columns than U, e.g. a "not intercepted"
outcome). The observed index is o = x~ * K + u~, K = Ca.shape[1].

What the sequence identifies. The action u_k acts on the observed process only through
the pair (u~_k, x_{k+1}) given x_k, whose law is q_i = Ca^T w_i with w_i(u, j) =
mu(u|i) P_ij(u) an arbitrary stochastic U x X table. For any factorisation Ca = T Ca' with T
stochastic, w_i' = T^T w_i is again a valid (mu', P') and (mu', P', Cs, Ca') gives the
observed sequence *exactly* the same law. So the action confusion is not identifiable
from the sequence, whatever Cs is (a free Ca is a flat ridge of the likelihood: EM crawls
along it and stops anywhere on it — why the joint EM of the last session was slow and
failed its check). Ca must come from outside, e.g. the classifier's confusion measured on
labelled emissions. The state confusion Cs is identified (up to relabelling the states,
excluded by starting from a diagonally dominant guess) when the chain's rows differ; the
tests check recovery within the observed-FIM error and the equality of likelihoods on the
ridge.

Algorithm: Baum–Welch on the structured model. E-step: the scaled forward–backward of
:mod:`adversary.em` (blocked for M <= 16), giving the expected transition counts xi and the
per-epoch posteriors gamma_k; M-step in closed form: P and mu from the marginals of xi (as
in :func:`adversary.estimate_em`), Cs[i, i'] proportional to sum_k P(x_k = i | o)
[x~_k = i'], rho = gamma_0. Acceleration: SQUAREM (Varadhan & Roland 2008, scheme S3,
step alpha = -|r|/|v|, with the "global" safeguards: alpha <= -1, halved towards -1 until the
extrapolated point is a valid parameter whose likelihood is not below the cycle's start,
then one stabilising EM step), so the likelihood never decreases. Start: the method of
moments w_i = (Ca^T)^+ q_i on the observed pair frequencies (exact when states are read
without error), mixed 10 % with the uniform law; Cs from the caller's guess.
Stops when one EM step moves no entry of (mu, P, Cs) by more than ``tol``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from control import stationary_occupation

from .em import _structured_A, posteriors, structured_estimate
from .estimate import Estimate, _normalise_rows, marginal_counts
from .trajectory import Trajectory, _check_stochastic


@dataclass(frozen=True, eq=False)
class JointEstimate:
    """EM with a jointly estimated state confusion (module doc).

    estimate : the (mu, P) estimate (method "em_joint"; ``transition_counts`` the expected
    hidden counts); state_confusion : (X, X) Cs_hat; action_confusion : (U, K) the Ca used;
    log_likelihood : log p(o) (plus the log prior when prior > 1) at the answer's
    parameters (before the last EM step);
    em_steps : E-steps run (SQUAREM runs about three per cycle); iterations : cycles;
    converged : whether the step tolerance was met."""

    estimate: Estimate
    state_confusion: np.ndarray
    action_confusion: np.ndarray
    log_likelihood: float
    em_steps: int
    iterations: int
    converged: bool


class _Model:
    """The observed sequence and the fixed parts of the likelihood; packs and unpacks
    theta = (mu, P, Cs, [Ca,] rho) as one vector for SQUAREM."""

    def __init__(self, observed, X, U, Ca, estimate_actions, prior=1.0, exact_states=False):
        self.X, self.U, self.K = X, U, Ca.shape[1]
        self.xt = observed.states
        self.ut = observed.actions
        if self.xt.max() >= X:
            raise ValueError(
                f"observed state label {int(self.xt.max())} is out of range 0..{X - 1}"
            )
        if self.ut.max() >= self.K:
            raise ValueError(
                f"observed action label {int(self.ut.max())} is out of range of the "
                f"action confusion's {self.K} outcomes"
            )
        self.estimate_actions = estimate_actions
        self.prior = float(prior)  # symmetric Dirichlet concentration on the rows of mu, P
        self.Ca = Ca
        self.CaO = Ca.T[self.ut]  # (n+1, U): Ca[u, u~_k]
        self.shapes = [(X, U), (U, X, X), (X, X)] + ([(U, self.K)] if estimate_actions else [])
        self.shapes.append((X * U,))
        self.sizes = [int(np.prod(s)) for s in self.shapes]
        self.exact_states = exact_states

    def pack(self, parts):
        return np.concatenate([np.asarray(p, float).ravel() for p in parts])

    def unpack(self, theta):
        out, k = [], 0
        for s, n in zip(self.shapes, self.sizes, strict=True):
            out.append(theta[k : k + n].reshape(s))
            k += n
        return out

    def emission(self, Cs, Ca):
        CaO = self.CaO if Ca is None else Ca.T[self.ut]
        return (Cs.T[self.xt][:, :, None] * CaO[:, None, :]).reshape(self.xt.size, -1)

    def counts(self, theta):
        """E-step at theta: (expected counts per parameter block, log p(o | theta), xi)."""
        X, U = self.X, self.U
        parts = self.unpack(theta)
        mu, P, Cs, rho = parts[0], parts[1], parts[2], parts[-1]
        Ca = parts[3] if self.estimate_actions else None
        if self.exact_states:
            gamma, c, xi = self._exact_posteriors(mu, P, rho, Ca)
        else:
            A = _structured_A(mu, P)
            Bo = self.emission(Cs, Ca)
            alpha, beta, c = posteriors(A, rho, Bo)
            xi = A * (alpha[:-1].T @ (Bo[1:] * beta[1:] / c[1:, None]))
            gamma = (alpha * beta).reshape(-1, X, U)
        xP, xmu = marginal_counts(xi, X, U)
        gx = gamma.sum(axis=2)
        cs = np.stack([np.bincount(self.xt, weights=gx[:, i], minlength=X) for i in range(X)])
        out = [xmu, xP, cs]
        if self.estimate_actions:
            gu = gamma.sum(axis=1)
            out.append(
                np.stack(
                    [np.bincount(self.ut, weights=gu[:, u], minlength=self.K) for u in range(U)]
                )
            )
        out.append(gamma[0].ravel())
        logpost = float(np.log(c).sum())
        if self.prior != 1.0:  # the MAP's log posterior; the counts get alpha - 1 each
            logpost += (self.prior - 1.0) * (np.log(mu).sum() + np.log(P).sum())
            out[0] = out[0] + (self.prior - 1.0)
            out[1] = out[1] + (self.prior - 1.0)
        return out, logpost, xi

    def _exact_posteriors(self, mu, P, rho, Ca):
        """States read exactly (Cs = I, which EM keeps): given the observed states the
        hidden actions are independent, P(u_k = u | o) proportional to
        mu(u|x_k) Ca[u, u~_k] P_{x_k x_(k+1)}(u) (rho(x_0, u) / mu at k = 0; no P factor at
        k = n), so the E-step is closed form, O(n U), with no forward-backward."""
        X, U = self.X, self.U
        x = self.xt
        CaO = self.CaO if Ca is None else Ca.T[self.ut]
        w = mu[x] * CaO
        w[0] = rho.reshape(X, U)[x[0]] * CaO[0]
        w[:-1] *= P[:, x[:-1], x[1:]].T
        c = w.sum(axis=1)
        post = w / c[:, None]
        M = X * U
        m0 = (x[:-1] * U)[:, None, None] * M + (x[1:] * U)[:, None, None]
        idx = m0 + np.arange(U)[None, :, None] * M + np.arange(U)[None, None, :]
        pair = post[:-1, :, None] * post[1:, None, :]
        xi = np.bincount(idx.ravel(), weights=pair.ravel(), minlength=M * M).reshape(M, M)
        gamma = np.zeros((x.size, X, U))
        gamma[np.arange(x.size), x] = post
        return gamma, c, xi

    def step(self, theta):
        """One EM step: (theta_new, log p(o | theta), xi)."""
        counts, loglik, xi = self.counts(theta)
        return self.pack([_normalise_rows(n) for n in counts]), loglik, xi

    def neg_loglik_logits(self, z):
        """(-log p(o) / n, its gradient) in per-row softmax logits z of theta: by Fisher's
        identity the gradient of a row's logits is its expected counts minus their total
        times the row (the complete-data score's conditional expectation)."""
        theta = self.pack([_softmax(b) for b in self.unpack(z)])
        counts, loglik, _ = self.counts(theta)
        grad = [
            n - n.sum(axis=-1, keepdims=True) * p
            for n, p in zip(counts, self.unpack(theta), strict=True)
        ]
        scale = self.xt.size
        return -loglik / scale, -self.pack(grad) / scale


def _softmax(z):
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _start(observed: Trajectory, X: int, U: int, Ca: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Method-of-moments (mu, P): w_i = (Ca^T)^+ q_i on the observed pair frequencies."""
    K = Ca.shape[1]
    q = np.zeros((X, K, X))
    np.add.at(q, (observed.states[:-1], observed.actions[:-1], observed.states[1:]), 1.0)
    q = _normalise_rows(q.reshape(X, -1)).reshape(X, K, X)
    w = np.einsum("uk,ikj->iuj", np.linalg.pinv(Ca.T), q)
    w = np.clip(w, 1e-3, None)
    w /= w.sum(axis=(1, 2), keepdims=True)
    mu = 0.9 * w.sum(axis=2) + 0.1 / U
    P = 0.9 * _normalise_rows(w).transpose(1, 0, 2) + 0.1 / X
    return mu, P


METHODS = ("squarem", "em", "lbfgs")


def _squarem(model: _Model, theta, max_iter, tol, *, accelerate):
    """EM cycles from theta, SQUAREM-accelerated unless ``accelerate`` is False (module
    doc). Returns (theta, log p(o) at the last E-step's input, xi, cycles, E-steps,
    converged)."""
    n_free = model.sizes[0] + model.sizes[1] + model.sizes[2]  # the tolerance's entries
    steps, converged, it = 0, False, 0
    loglik = -np.inf
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
        t1, L0, xi = model.step(theta)
        steps += 1
        if L0 < loglik - 1e-8 * abs(loglik):
            raise RuntimeError(f"EM: log-likelihood decreased at cycle {it} ({loglik} -> {L0})")
        loglik = L0
        r = t1 - theta
        if np.abs(r[:n_free]).max() < tol:
            theta, converged = t1, True
            break
        if not accelerate:
            theta = t1
            continue
        t2, _, _ = model.step(t1)
        steps += 1
        v = t2 - t1 - r
        nv = np.linalg.norm(v)
        alpha = -1.0 if nv == 0 else min(-1.0, -np.linalg.norm(r) / nv)
        while True:
            cand = t2 if alpha == -1.0 else theta - 2 * alpha * r + alpha**2 * v
            if cand.min() >= 0:
                new, L_cand, _ = model.step(cand)
                steps += 1
                if alpha == -1.0 or L_cand >= L0:
                    theta = new
                    break
            alpha = (alpha - 1.0) / 2.0 if alpha < -1.5 else -1.0
    return theta, loglik, xi, it, steps, converged


def estimate_em_joint(
    observed: Trajectory,
    n_states: int,
    n_actions: int,
    action_confusion: np.ndarray,
    state_confusion: np.ndarray,
    *,
    max_iter: int = 2000,
    tol: float = 1e-7,
    method: str = "squarem",
    prior: float = 1.0,
    _estimate_actions: bool = False,
) -> JointEstimate:
    """EM estimate of (mu, P) and of the state confusion Cs (module doc).

    observed : the adversary's sequence (states x~_k in 0..X-1, actions u~_k in 0..K-1);
    n_states, n_actions : X and U of the radar's (hidden) chain; action_confusion : (U, K)
    the known Ca (rows stochastic; K >= U, e.g. with a "not intercepted" column);
    state_confusion : (X, X) the starting guess for Cs (e.g. the receiver's own
    calibration), diagonally dominant so that the states are not relabelled; max_iter :
    cap on L-BFGS iterations and on EM cycles; tol : stop when an EM step moves no entry of
    (mu, P, Cs) by more than this; method : "squarem" (default: SQUAREM-accelerated EM),
    "lbfgs" (L-BFGS on the row logits with the score from Fisher's identity, then SQUAREM
    to the tolerance; fewer E-steps where the likelihood is flat) or "em" (plain
    Baum-Welch); prior : a symmetric Dirichlet(prior) on every row of mu and P (1: none,
    the MLE; > 1: the MAP, which an uninformative sequence leaves at the uniform prior
    mean). ``_estimate_actions`` also re-estimates Ca: not identifiable (module doc),
    kept only to show that in benchmarks/bench_adversary.py.
    """
    if not isinstance(observed, Trajectory):
        raise TypeError(f"observed must be a Trajectory, got {type(observed).__name__}")
    X, U = int(n_states), int(n_actions)
    Ca = _check_stochastic("action_confusion", action_confusion)
    Cs = _check_stochastic("state_confusion", state_confusion)
    if Ca.shape[0] != U or Ca.shape[1] < U:
        raise ValueError(f"action_confusion must have shape (U, K >= U), U = {U}; got {Ca.shape}")
    if Cs.shape != (X, X):
        raise ValueError(f"state_confusion must have shape (X, X) = {(X, X)}, got {Cs.shape}")
    if np.linalg.matrix_rank(Ca) < U and prior == 1.0:
        raise ValueError(
            "action_confusion has rank < U: two actions are read alike, so the MLE of (mu, P) "
            "is not unique; give a prior > 1 (the MAP)"
        )
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not (np.isfinite(prior) and prior >= 1.0):
        raise ValueError(f"prior (a Dirichlet concentration) must be >= 1, got {prior!r}")
    exact = bool(np.array_equal(Cs, np.eye(X)))  # EM keeps Cs = I: the closed-form E-step
    model = _Model(observed, X, U, Ca, _estimate_actions, prior, exact)
    mu0, P0 = _start(observed, X, U, Ca)
    parts = [mu0, P0, Cs] + ([Ca] if _estimate_actions else []) + [np.full(X * U, 1 / (X * U))]
    theta = model.pack(parts)
    steps = 0
    if method == "lbfgs":
        z0 = np.log(np.maximum(theta, 1e-12))
        out = minimize(
            model.neg_loglik_logits,
            z0,
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": int(max_iter), "gtol": 1e-10, "ftol": 1e-15, "maxcor": 30},
        )
        steps += int(out.nfev)
        theta = model.pack([_softmax(b) for b in model.unpack(out.x)])
    theta, loglik, xi, it, more, converged = _squarem(
        model, theta, int(max_iter), tol, accelerate=method != "em"
    )
    steps += more
    parts = model.unpack(theta)
    mu, P, Cs_hat = parts[0], parts[1], parts[2]
    info = {
        "iterations": it,
        "em_steps": steps,
        "log_likelihood": loglik,
        "converged": converged,
        "tol": tol,
    }
    est = structured_estimate("em_joint", observed.n_transitions, xi, mu, P, info)
    Ca_out = parts[3] if _estimate_actions else Ca
    return JointEstimate(est, Cs_hat, Ca_out, loglik, steps, it, converged)


def joint_score(
    observed: Trajectory,
    mu: np.ndarray,
    P: np.ndarray,
    state_confusion: np.ndarray,
    action_confusion: np.ndarray,
) -> np.ndarray:
    """Observed-data score about (mu, P, Cs) at the given parameters, by Fisher's identity:
    per row, E[n_k | o]/p_k - E[n_last | o]/p_last for the free entries k < last. Order:
    the structured (mu, P) of :func:`adversary.observed_score`, then Cs[i, i'] (i' < X-1) at
    i*(X-1) + i'. y_0 from the stationary law (a fixed nuisance)."""
    mu, P = np.asarray(mu, float), np.asarray(P, float)
    U, X, _ = P.shape
    Ca = _check_stochastic("action_confusion", action_confusion)
    Cs = _check_stochastic("state_confusion", state_confusion)
    model = _Model(observed, X, U, Ca, False)
    rho = stationary_occupation(P, mu).ravel()
    (xmu, xP, cs, _), _, _ = model.counts(model.pack([mu, P, Cs, rho]))

    def free(n, p):  # an entry held at 0 has no expected count: its term is 0
        r = np.divide(n, p, out=np.zeros_like(n), where=p > 0)
        return r[..., :-1] - r[..., -1:]

    return np.concatenate(
        [free(xmu, mu).ravel(), free(xP, P).transpose(1, 0, 2).ravel(), free(cs, Cs).ravel()]
    )


def hmm_log_likelihood(
    observed: Trajectory,
    mu: np.ndarray,
    P: np.ndarray,
    state_confusion: np.ndarray,
    action_confusion: np.ndarray,
) -> float:
    """log p(o | mu, P, Cs, Ca) of the observed sequence, y_0 from the stationary law.

    observed : the sequence; mu (X, U), P (U, X, X) : the plan and transitions;
    state_confusion : (X, X) Cs; action_confusion : (U, K) Ca."""
    mu, P = np.asarray(mu, float), np.asarray(P, float)
    U, X, _ = P.shape
    Ca = _check_stochastic("action_confusion", action_confusion)
    model = _Model(observed, X, U, Ca, False)
    rho = stationary_occupation(P, mu).ravel()
    Bo = model.emission(_check_stochastic("state_confusion", state_confusion), None)
    _, _, c = posteriors(_structured_A(mu, P), rho, Bo)
    return float(np.log(c).sum())
