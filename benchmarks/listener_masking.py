"""Masking against a listening adversary (issue 19, item 5): at one cost budget, the label
FIM-masked plans, the maximum-entropy plan and the intercept-masked plan, judged by what a
listener learns about the plan mu.

Run: python benchmarks/listener_masking.py [--budget 0.2] [--n 20000] [--runs 8] [--seed 0]

Model: control.paper_model() (10 x 4), unmasked plan from control.solve_plan. The listener
reads the state exactly and the mode through the classifier confusion CA below (rows: true
coarse scan, coarse track, fine scan, fine track; columns: the same read, then "not
intercepted"): coarse modes confused with each other 20 %, fine modes 21 %, and the fine
(narrow-beam) modes not intercepted 30 % of epochs against 6 % for the wide coarse beams.
For every plan: log det of the efficient information about mu for the listener
(control.intercept_logdet(block="policy")) and for the label adversary
(control.fisher.logdet(structured, policy)); the CRB prediction of the listener's
E|mu_hat - mu|^2 = tr([F_int^-1]_mu)/N; and the Monte Carlo: R seeded trajectories of N
transitions read through CA, adversary.estimate_em_joint with the state confusion I (the
known-confusion EM, closed-form E-step; tol 1e-5, far below the sampling error), mean
squared error and summed TV of mu_hat with their standard errors.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402

import numpy as np  # noqa: E402

import adversary as adv  # noqa: E402
import control  # noqa: E402

CA = np.array(
    [
        [0.70, 0.20, 0.02, 0.02, 0.06],
        [0.20, 0.70, 0.02, 0.02, 0.06],
        [0.02, 0.02, 0.45, 0.21, 0.30],
        [0.02, 0.02, 0.21, 0.45, 0.30],
    ]
)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=0.2)
    ap.add_argument("--n", type=int, default=20_000)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    mdp = control.paper_model()
    X, U = mdp.n_states, mdp.n_actions
    pi0 = control.solve_plan(mdp).pi
    b = args.budget
    plans = {
        "label exact": control.MaskingProblem(mdp, pi0).solve_budget(b).pi,
        "label structured_mu": control.MaskingProblem(mdp, pi0, fisher_form="structured_mu")
        .solve_budget(b)
        .pi,
        "max entropy": control.max_entropy_plan(mdp, pi0, b).pi,
    }
    res = control.mask_intercept(mdp, pi0, b, CA)
    plans["intercept"] = res.pi
    print(f"paper model {X} x {U}, budget {b}; intercept masking: start {res.start}, "
          f"objectives {res.objectives}, {res.status}")  # fmt: skip
    print(f"listener N = {args.n}, {args.runs} runs per plan, seed {args.seed}\n")
    print("plan                  cost+   logdet_int  logdet_lab  CRB E|d mu|^2   "
          "MC E|d mu|^2        MC TV(mu)")  # fmt: skip
    ss = np.random.SeedSequence(args.seed)
    for (name, pi), child in zip(plans.items(), ss.spawn(len(plans)), strict=True):
        pi = np.clip(pi, 0, None)
        pi = pi / pi.sum()
        mu = pi / pi.sum(axis=1, keepdims=True)
        cost = float(np.sum(mdp.c * pi) / np.sum(mdp.c * pi0) - 1)
        li = control.intercept_logdet(pi, mdp.P, CA, "policy")
        ll = control.fisher.logdet(pi, mdp.P, "structured", "policy")
        F = control.intercept_fim(pi, mdp.P, CA)
        r = X * (U - 1)
        crb = float(np.trace(np.linalg.inv(F)[:r, :r])) / args.n
        rng = np.random.default_rng(child)
        se2, tv = [], []
        conf = adv.Confusion(actions=CA)
        for _ in range(args.runs):
            traj = adv.sample_trajectory(mdp, mu, args.n, rng)
            obs = adv.observe(traj, conf, rng)
            est = adv.estimate_em_joint(obs, X, U, CA, np.eye(X), tol=1e-5).estimate
            # free entries (u < U-1), the CRB's parameters
            se2.append(float(np.sum((est.policy[:, :-1] - mu[:, :-1]) ** 2)))
            tv.append(0.5 * float(np.abs(est.policy - mu).sum()))
        se2, tv = np.array(se2), np.array(tv)
        k = np.sqrt(len(se2))
        print(f"{name:<20} {cost:6.3f} {li:11.3f} {ll:11.3f} {crb:14.3e}   "
              f"{se2.mean():.3e} +- {se2.std(ddof=1) / k:.1e}   "
              f"{tv.mean():.3f} +- {tv.std(ddof=1) / k:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
