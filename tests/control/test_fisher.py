"""control.fisher: closed forms against direct routes (DESIGN §5, eq:AugTrans, eq:detFIM1)."""

import numpy as np
import pytest

from control import MDP, fisher, paper_model, random_mdp, solve_plan, stationary_occupation

SIZES = [(2, 2), (3, 2), (3, 3)]


def _interior_plan(n_states, n_actions, seed):
    """A random MDP and the occupation measure of a random fully mixed policy."""
    rng = np.random.default_rng(seed)
    mdp = random_mdp(n_states, n_actions, rng, concentration=2.0)
    mu = rng.dirichlet(np.full(n_actions, 2.0), size=n_states)
    return mdp, stationary_occupation(mdp.P, mu)


def _fim_A_entry_by_entry(pi, P):
    """F_A from its definition: sum_m a_m sum_k A_mk s_k s_k^T, with a_m the stationary law of
    A (computed from A) and s_k(n) = d log A_mk / d a_mn = [k = n]/A_mk - [k = M-1]/A_m,M-1."""
    chain = fisher.augmented_chain(pi, P)
    A, a = chain.A, chain.stationary
    M = A.shape[0]
    r = M * (M - 1)
    F = np.zeros((r, r))
    for m in range(M):
        for k in range(M):
            s = np.zeros(M - 1)
            if k < M - 1:
                s[k] += 1.0 / A[m, k]
            else:
                s[:] -= 1.0 / A[m, M - 1]
            for n in range(M - 1):
                for n2 in range(M - 1):
                    F[m * (M - 1) + n, m * (M - 1) + n2] += a[m] * A[m, k] * s[n] * s[n2]
    return F


def _theta(pi, P):
    """Free parameters theta = (mu, P) in fim's order."""
    mu = fisher.policy_from_occupation(pi)
    return np.concatenate([mu[:, :-1].ravel(), np.transpose(P, (1, 0, 2))[:, :, :-1].ravel()])


def _A_of_theta(theta, n_states, n_actions):
    """A(theta) (eq:AugTrans) with the last entry of every simplex = 1 - sum of the others."""
    k = n_states * (n_actions - 1)
    mu = theta[:k].reshape(n_states, n_actions - 1)
    mu = np.concatenate([mu, 1 - mu.sum(axis=1, keepdims=True)], axis=1)
    Pf = theta[k:].reshape(n_states, n_actions, n_states - 1)
    Pf = np.concatenate([Pf, 1 - Pf.sum(axis=2, keepdims=True)], axis=2)  # [i, u, j]
    M = n_states * n_actions
    return np.einsum("iuj,jv->iujv", Pf, mu).reshape(M, M)


def _score_fd(f, theta, h=1e-6):
    """Central-difference Jacobian of f (returns an array) with respect to theta."""
    cols = []
    for k in range(theta.size):
        e = np.zeros_like(theta)
        e[k] = h
        cols.append((f(theta + e) - f(theta - e)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize(("n_states", "n_actions"), SIZES)
@pytest.mark.parametrize("seed", range(3))
def test_exact_form_equals_slogdet_of_fim_built_entry_by_entry(n_states, n_actions, seed):
    mdp, pi = _interior_plan(n_states, n_actions, seed)
    F = _fim_A_entry_by_entry(pi, mdp.P)
    sign, value = np.linalg.slogdet(F)
    assert sign == 1.0
    np.testing.assert_allclose(fisher.logdet(pi, mdp.P, "exact"), value, rtol=1e-10)
    np.testing.assert_allclose(fisher.fim(pi, mdp.P, "A"), F, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(("n_states", "n_actions"), SIZES)
def test_structured_fim_equals_score_outer_products(n_states, n_actions):
    mdp, pi = _interior_plan(n_states, n_actions, 7)
    theta = _theta(pi, mdp.P)
    A = _A_of_theta(theta, n_states, n_actions)
    np.testing.assert_allclose(A, fisher.augmented_chain(pi, mdp.P).A, atol=1e-14)
    # score of one transition m -> n: grad_theta log A_mn (finite differences), weighted
    # by the stationary probability pi_m A_mn of that transition
    scores = _score_fd(lambda t: np.log(_A_of_theta(t, n_states, n_actions)), theta)
    w = pi.ravel()[:, None] * A
    F = np.einsum("mn,mna,mnb->ab", w, scores, scores)
    np.testing.assert_allclose(fisher.fim(pi, mdp.P, "structured"), F, rtol=1e-6, atol=1e-6)
    sign, value = np.linalg.slogdet(F)
    assert sign == 1.0
    np.testing.assert_allclose(fisher.logdet(pi, mdp.P, "structured"), value, rtol=1e-6)


@pytest.mark.parametrize("params", ["A", "structured"])
def test_fim_is_minus_the_hessian_of_the_expected_log_likelihood(params):
    mdp, pi = _interior_plan(2, 2, 11)
    n_states, n_actions = pi.shape
    A0 = fisher.augmented_chain(pi, mdp.P).A
    w = pi.ravel()[:, None] * A0  # true transition law

    if params == "A":
        theta0 = A0[:, :-1].ravel()

        def A_of(t):
            a = t.reshape(A0.shape[0], -1)
            return np.concatenate([a, 1 - a.sum(axis=1, keepdims=True)], axis=1)
    else:
        theta0 = _theta(pi, mdp.P)

        def A_of(t):
            return _A_of_theta(t, n_states, n_actions)

    def grad(t):  # analytic gradient of the expected log-likelihood via FD of log A
        return np.einsum("mn,mna->a", w, _score_fd(lambda s: np.log(A_of(s)), t, h=1e-7))

    H = _score_fd(grad, theta0, h=1e-4)
    np.testing.assert_allclose(-0.5 * (H + H.T), fisher.fim(pi, mdp.P, params), rtol=1e-4,
                               atol=1e-4)  # fmt: skip


@pytest.mark.parametrize(("n_states", "n_actions"), SIZES)
def test_structured_fim_is_jacobian_transform_of_fim_A(n_states, n_actions):
    mdp, pi = _interior_plan(n_states, n_actions, 3)
    theta = _theta(pi, mdp.P)
    J_fd = _score_fd(lambda t: _A_of_theta(t, n_states, n_actions)[:, :-1].ravel(), theta, h=1e-6)
    J = fisher.structured_jacobian(pi, mdp.P)
    np.testing.assert_allclose(J, J_fd, atol=1e-8)
    F_A = fisher.fim(pi, mdp.P, "A")
    np.testing.assert_allclose(J.T @ F_A @ J, fisher.fim(pi, mdp.P, "structured"), rtol=1e-10,
                               atol=1e-10)  # fmt: skip


@pytest.mark.parametrize("params", ["A", "structured"])
def test_fim_slogdet_equals_logdet(params):
    mdp, pi = _interior_plan(3, 3, 21)
    form = "exact" if params == "A" else "structured"
    sign, value = np.linalg.slogdet(fisher.fim(pi, mdp.P, params))
    assert sign == 1.0
    np.testing.assert_allclose(value, fisher.logdet(pi, mdp.P, form), rtol=1e-12)


def test_structured_blocks_add_up_and_policy_block_is_its_own_fim():
    mdp, pi = _interior_plan(3, 2, 4)
    P = mdp.P
    both = fisher.logdet(pi, P, "structured", "both")
    policy = fisher.logdet(pi, P, "structured", "policy")
    transition = fisher.logdet(pi, P, "structured", "transition")
    np.testing.assert_allclose(both, policy + transition, rtol=1e-12)
    k = pi.shape[0] * (pi.shape[1] - 1)
    F = fisher.fim(pi, P, "structured")
    np.testing.assert_allclose(np.linalg.slogdet(F[:k, :k])[1], policy, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.slogdet(F[k:, k:])[1], transition, rtol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_paper_form_differs_from_exact_by_sum_log_pi(seed):
    mdp, pi = _interior_plan(4, 3, seed)
    gap = fisher.logdet(pi, mdp.P, "paper") - fisher.logdet(pi, mdp.P, "exact")
    np.testing.assert_allclose(gap, np.sum(np.log(pi)), rtol=1e-12)


@pytest.mark.parametrize(
    ("form", "block"),
    [("exact", "both"), ("paper", "both"), ("structured", "both"),
     ("structured", "policy"), ("structured", "transition")],
)  # fmt: skip
def test_gradient_matches_finite_differences(form, block):
    mdp, pi = _interior_plan(3, 3, 5)
    g = fisher.logdet_grad(pi, mdp.P, form, block)
    fd = _score_fd(
        lambda p: np.array(fisher.logdet(p.reshape(pi.shape), mdp.P, form, block, check=False)),
        pi.ravel(),
        h=1e-7,
    ).reshape(pi.shape)
    np.testing.assert_allclose(g, fd, rtol=1e-6)


def test_deterministic_plan_gives_signed_infinities_never_nan():
    mdp = paper_model()
    pi = solve_plan(mdp).pi
    assert fisher.logdet(pi, mdp.P, "exact") == np.inf
    assert fisher.logdet(pi, mdp.P, "structured", "policy") == np.inf
    assert fisher.logdet(pi, mdp.P, "structured", "transition") == -np.inf
    assert fisher.logdet(pi, mdp.P, "structured", "both") == -np.inf  # |X| = 10 >= 3
    assert np.isfinite(fisher.logdet(pi, mdp.P, "paper"))
    # the +-inf is the limit along interior plans approaching the vertex
    uniform = np.full(pi.shape, 0.25)
    values = []
    for eps in (1e-2, 1e-4, 1e-6):
        p = stationary_occupation(mdp.P, (1 - eps) * solve_plan(mdp).policy + eps * uniform)
        values.append(fisher.logdet(p, mdp.P, "exact"))
    assert values[0] < values[1] < values[2]
    g = fisher.logdet_grad(pi, mdp.P, "exact")
    assert not np.any(np.isnan(g))
    with pytest.raises(ValueError, match=r"fim: pi\[0, 0\] = 0.0 is not > 0.*logdet\(\)"):
        fisher.fim(pi, mdp.P, "A")


def test_structured_both_block_is_finite_at_a_vertex_for_two_states():
    # b = |X| - 2 = 0: the mu block's +inf and the P block's -inf cancel in the limit
    mdp = random_mdp(2, 2, np.random.default_rng(0))
    pi = stationary_occupation(mdp.P, np.array([[1.0, 0.0], [0.0, 1.0]]))
    assert np.isfinite(fisher.logdet(pi, mdp.P, "structured", "both"))


def test_bad_input_is_named():
    mdp, pi = _interior_plan(3, 2, 0)
    with pytest.raises(ValueError, match="unknown Fisher form 'nope'"):
        fisher.logdet(pi, mdp.P, "nope")
    with pytest.raises(ValueError, match="unknown FIM parameterisation 'B'"):
        fisher.fim(pi, mdp.P, "B")
    with pytest.raises(ValueError, match="not stationary for P"):
        fisher.fim(np.full((3, 2), 1 / 6) + np.array([[0.05, 0]] + [[0, 0]] * 2) - 0.05 / 6,
                   mdp.P)  # fmt: skip
    P0 = mdp.P.copy()
    P0[0, 0] = [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"P\[0, 0, 1\] = 0.0"):
        fisher.logdet(pi, MDP(P0, mdp.c).P, "exact", check=False)


@pytest.mark.slow
def test_monte_carlo_count_mle_covariance_matches_inverse_fim():
    """N Cov(A_hat) -> F_A^{-1} (eq:CLT with sqrt(N), eq:CRB), seeded, X = U = 2 (M = 4)."""
    rng = np.random.default_rng(20261213)
    mdp, pi = _interior_plan(2, 2, 1)
    A = fisher.augmented_chain(pi, mdp.P).A
    M = A.shape[0]
    n_rep, n_steps = 2000, 4000
    cum = np.cumsum(A, axis=1)
    cum[:, -1] = 1.0
    state = rng.choice(M, size=n_rep, p=pi.ravel())  # start in the stationary law
    counts = np.zeros((n_rep, M * M), dtype=np.int64)
    for _ in range(n_steps):
        nxt = (rng.random(n_rep)[:, None] > cum[state]).sum(axis=1)
        counts[np.arange(n_rep), state * M + nxt] += 1
        state = nxt
    counts = counts.reshape(n_rep, M, M)
    A_hat = counts / counts.sum(axis=2, keepdims=True)  # count MLE (every row visited)
    err = np.sqrt(n_steps) * (A_hat - A)[:, :, :-1].reshape(n_rep, -1)
    F = fisher.fim(pi, mdp.P, "A")
    r = F.shape[0]
    # 1) Mahalanobis: N (a_hat - a)^T F (a_hat - a) ~ chi^2_r asymptotically; its mean over
    # n_rep replicates has std sqrt(2 r / n_rep); 5 sigma, plus the O(r / (N pi_min)) bias of
    # the ratio estimator (E[N pi_m / N_m] - 1 <~ 10 / (N pi_m), generous).
    d2 = np.einsum("ra,ab,rb->r", err, F, err)
    bias = r * 10.0 / (n_steps * pi.min())
    assert abs(d2.mean() - r) < 5 * np.sqrt(2 * r / n_rep) + bias
    # 2) entrywise N Cov vs F^{-1}: a sample covariance entry has std
    # sqrt((S_kl^2 + S_kk S_ll) / (n_rep - 1)) under normality; 5 sigma plus relative bias.
    S = np.linalg.inv(F)
    C = np.cov(err, rowvar=False)
    sd = np.sqrt((S**2 + np.outer(np.diag(S), np.diag(S))) / (n_rep - 1))
    assert np.all(np.abs(C - S) < 5 * sd + 10.0 / (n_steps * pi.min()) * np.abs(S))
