r"""The listening adversary's inference from its intercepts: a mode classifier and a state
view, each with its confusion matrix (docs/intercept.md).

Mode classifier (:class:`ModeClassifier`): linear discriminant analysis on the standardised
epoch features of :data:`sim.intercept.receiver.FEATURES` — Gaussian class-conditional
densities with one pooled covariance, shrunk towards its mean eigenvalue,
Sigma_s = (1 - lambda) Sigma + lambda (tr Sigma / F) I with lambda = ``SHRINKAGE`` (the count
features are discrete and some are constant across modes, so the raw pooled covariance can
be singular), class priors the training frequencies; features with zero spread in training
are dropped. Score of class c: z^T Sigma_s^-1 m_c - m_c^T Sigma_s^-1 m_c / 2 + log pi_c. An
epoch without a detected pulse is classified "not intercepted" (label U).

State view (:class:`StateView`): the host's own side — its range class to the radar and
the on/off pattern of the scene's jammers (up to ``MAX_JAMMERS``) — mapped to the radar
state most frequent with that view in training (unseen views: the most frequent state).

Confusions: C[true, inferred] estimated by 2-fold cross-validation on the training epochs
(fit on one half, count on the other, both ways): each row the out-of-fold frequencies
(uniform for a row training never visited), floored at ``FLOOR`` and renormalised, so an
outcome training never produced keeps a small probability (EM's likelihood never
vanishes) while rows that training saw alike stay exactly alike (a pseudo-count per cell
would make rows differ with their visit counts, and EM would read that difference as
information: an out-of-range receiver would "learn" the most trained mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: shrinkage lambda of the pooled covariance
SHRINKAGE = 0.1
#: floor of every entry of the cross-validated confusion matrices (before renormalising)
FLOOR = 1e-4
#: jammers beyond this many are left out of the state view (2^J views per range class)
MAX_JAMMERS = 4


@dataclass(frozen=True, eq=False)
class ModeClassifier:
    """A fitted LDA over U modes (module doc); ``predict`` gives 0..U-1 or U (none)."""

    n_modes: int
    keep: np.ndarray  # (F,) bool, the features used
    centre: np.ndarray  # (F',) training mean
    scale: np.ndarray  # (F',) training std
    weights: np.ndarray  # (C, F') Sigma_s^-1 m_c of the classes present
    offsets: np.ndarray  # (C,) -m_c^T Sigma_s^-1 m_c / 2 + log pi_c
    classes: np.ndarray  # (C,) int, the modes present in training

    @classmethod
    def fit(cls, features: np.ndarray, labels: np.ndarray, n_modes: int) -> ModeClassifier:
        """From (n, F) features (NaN rows: not intercepted, ignored) and (n,) true modes."""
        X = np.asarray(features, dtype=float)
        y = np.asarray(labels, dtype=int)
        ok = np.all(np.isfinite(X), axis=1)
        X, y = X[ok], y[ok]
        F = features.shape[1]
        if X.shape[0] == 0:
            return cls(n_modes, np.zeros(F, bool), np.zeros(0), np.zeros(0),
                       np.zeros((0, 0)), np.zeros(0), np.zeros(0, int))  # fmt: skip
        sd = X.std(axis=0)
        keep = sd > 1e-12 * np.maximum(np.abs(X).max(axis=0), 1.0)
        centre, scale = X[:, keep].mean(axis=0), sd[keep]
        Z = (X[:, keep] - centre) / scale
        classes = np.unique(y)
        means = np.array([Z[y == c].mean(axis=0) for c in classes])
        resid = Z - means[np.searchsorted(classes, y)]
        dof = max(Z.shape[0] - classes.size, 1)
        S = resid.T @ resid / dof
        k = S.shape[0]
        if k:
            S = (1 - SHRINKAGE) * S + SHRINKAGE * (np.trace(S) / k + 1e-9) * np.eye(k)
        W = np.linalg.solve(S, means.T).T if k else np.zeros((classes.size, 0))
        prior = np.array([np.mean(y == c) for c in classes])
        off = -0.5 * np.sum(W * means, axis=1) + np.log(prior)
        return cls(n_modes, keep, centre, scale, W, off, classes)

    def predict(self, features: np.ndarray) -> np.ndarray:
        """(n,) classified mode per row, U where the row is not intercepted (NaN)."""
        X = np.atleast_2d(np.asarray(features, dtype=float))
        out = np.full(X.shape[0], self.n_modes, dtype=int)
        ok = np.all(np.isfinite(X), axis=1)
        if not ok.any() or self.classes.size == 0:
            return out
        Z = (X[ok][:, self.keep] - self.centre) / self.scale
        out[ok] = self.classes[np.argmax(Z @ self.weights.T + self.offsets, axis=1)]
        return out

    def to_dict(self) -> dict:
        return {
            "n_modes": self.n_modes,
            "keep": self.keep.tolist(),
            "centre": self.centre.tolist(),
            "scale": self.scale.tolist(),
            "weights": self.weights.tolist(),
            "offsets": self.offsets.tolist(),
            "classes": self.classes.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> ModeClassifier:
        k = int(np.sum(d["keep"]))
        return cls(
            int(d["n_modes"]),
            np.asarray(d["keep"], dtype=bool),
            np.asarray(d["centre"], dtype=float),
            np.asarray(d["scale"], dtype=float),
            np.asarray(d["weights"], dtype=float).reshape(len(d["classes"]), k),
            np.asarray(d["offsets"], dtype=float),
            np.asarray(d["classes"], dtype=int),
        )


@dataclass(frozen=True, eq=False)
class StateView:
    """view index -> inferred state (module doc)."""

    view_map: np.ndarray  # (V,) int

    @classmethod
    def fit(cls, views: np.ndarray, states: np.ndarray, n_views: int, n_states: int) -> StateView:
        counts = np.zeros((n_views, n_states))
        np.add.at(counts, (np.asarray(views, int), np.asarray(states, int)), 1.0)
        overall = int(np.argmax(counts.sum(axis=0)))
        vm = np.where(counts.sum(axis=1) > 0, np.argmax(counts, axis=1), overall)
        return cls(vm.astype(int))

    def predict(self, views: np.ndarray) -> np.ndarray:
        return self.view_map[np.asarray(views, dtype=int)]


def view_index(range_class: int, jammer_on: np.ndarray, n_jammers: int) -> int:
    """The state view of an epoch: range class x jammer on/off pattern (module doc)."""
    j = min(n_jammers, MAX_JAMMERS)
    bits = np.asarray(jammer_on, dtype=int)[:j]
    return int(range_class) * 2**j + int(np.sum(bits * 2 ** np.arange(bits.size)))


def n_views(n_range_classes: int, n_jammers: int) -> int:
    return n_range_classes * 2 ** min(n_jammers, MAX_JAMMERS)


def confusion(true: np.ndarray, inferred: np.ndarray, n_true: int, n_inferred: int) -> np.ndarray:
    """(n_true, n_inferred) row-stochastic C[true, inferred] (module doc: frequencies,
    uniform for an unvisited row, floored at FLOOR)."""
    N = np.zeros((n_true, n_inferred))
    np.add.at(N, (np.asarray(true, int), np.asarray(inferred, int)), 1.0)
    n = N.sum(axis=1, keepdims=True)
    freq = np.where(n > 0, N / np.maximum(n, 1.0), 1.0 / n_inferred)
    return (freq + FLOOR) / (1.0 + n_inferred * FLOOR)


def cross_validated(fit, predict_of, n: int) -> np.ndarray:
    """(n,) out-of-fold predictions of a 2-fold split (even / odd epochs): ``fit(idx)``
    returns a model fitted on the epochs idx, ``predict_of(model, idx)`` its predictions."""
    out = np.zeros(n, dtype=int)
    idx = np.arange(n)
    for a, b in ((idx[0::2], idx[1::2]), (idx[1::2], idx[0::2])):
        if b.size:
            out[b] = predict_of(fit(a), b)
    return out
