"""Issue 17's "Done when" at seeds 0-9: the data-chosen state on the shipped moving scenes.

    python benchmarks/eval_state.py [--scenarios scenarios/default.toml scenarios/engine.toml]
                                    [--seeds 0 1 ... 9] [--jobs 2] [--json out.json]
                                    [--set run.exploration='"balanced"' ...]

For each scenario and seed, one whole ``mfrsim run`` pipeline (``run_scenario``, no log, no
plots): the exploration on the state-free round-robin policy, the state of
``[control.state]`` chosen on it (docs/state.md), the MDP, the masked plan and the closed
loop on that state. Printed per run: the chosen features and states, the reachable SINR
bins, the joint Markov test of the final state (order 1 against order 2 and the previous
action; bootstrap p and the asymptotic p of both G tests), the fewest transitions of a
(state, action) pair, and for cost, occupation and the adversary's two errors whether the
closed loop fell inside its 99 % predictive interval and its predictive quantile; then per
scenario the counts against the issue's bars (>= 9 of 10 seeds not rejected at 1 % and
inside; mean quantile in 0.3-0.7; every pair >= 50), seeds 0-4 (design) and 5-9 (held out)
apart, and the prior comparison (blocked-CV log score of the symmetric and the
support-aware Dirichlet prior, control.compare_priors).
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor, as_completed  # noqa: E402

import numpy as np  # noqa: E402

QUANTITIES = ("cost", "occupation_tv", "adversary_tv_policy", "adversary_tv_P")
ALPHA = 0.01


def one(path: str, seed: int, overrides: tuple[str, ...] = ()) -> dict:
    from sim import load_scenario
    from sim.analysis.run import run_scenario

    t = time.process_time()
    scn = load_scenario(path, seed=seed, overrides=list(overrides))
    s, _ = run_scenario(scn, None, log=False, plots=False)
    st = s["state"]
    return {
        "scenario": path,
        "seed": seed,
        "overrides": list(overrides),
        "n_exploration": s["n_epochs"]["exploration"],
        "cpu_s": time.process_time() - t,
        "features": st["features"],
        "n_states": st["n_states"],
        "sinr_bins": sorted(set(st["state_bin"])),
        "bootstrap_p": st["markov"]["bootstrap_p"],
        "p_order": st["markov"]["order"]["p_value"],
        "p_previous_action": st["markov"]["previous_action"]["p_value"],
        "markov_ok": st["markov_ok"],
        "power": (st["design"]["markov_test_power"] or {}).get("power"),
        "min_pair_count": s["min_pair_count"],
        "inside": {k: bool(s["inside_predicted"][k]) for k in QUANTITIES},
        "quantile": {k: s["realised"]["predictive_quantile"][k] for k in QUANTITIES},
        "prior": st.get("prior_comparison"),
        "warnings": [w["code"] for w in s["warnings"]],
    }


def table(rows: list[dict]) -> str:
    head = (
        "| seed | features | states | SINR bins | boot p | p order | p prev. u | min pair "
        "| inside (c, occ, mu, P) | quantiles (c, occ, mu, P) |\n"
        "|---|---|---|---|---|---|---|---|---|---|"
    )
    out = [head]
    for r in rows:
        ins = "".join("y" if r["inside"][k] else "n" for k in QUANTITIES)
        q = ", ".join(f"{r['quantile'][k]:.2f}" for k in QUANTITIES)
        out.append(
            f"| {r['seed']}{'' if r['seed'] < 5 else ' (held out)'} | "
            f"{', '.join(r['features']) or 'none'} | {r['n_states']} | {len(r['sinr_bins'])} | "
            f"{r['bootstrap_p']:.3g} | {r['p_order']:.2g} | {r['p_previous_action']:.2g} | "
            f"{r['min_pair_count']} | {ins} | {q} |"
        )
    return "\n".join(out)


def verdict(rows: list[dict]) -> list[str]:
    n = len(rows)
    lines = []
    for name, sel in (
        ("all", rows),
        ("0-4", [r for r in rows if r["seed"] < 5]),
        ("5-9", [r for r in rows if r["seed"] >= 5]),
    ):
        if not sel:
            continue
        ok = sum(r["bootstrap_p"] >= ALPHA for r in sel)
        ok_asym = sum(min(r["p_order"], r["p_previous_action"]) >= ALPHA for r in sel)
        pairs = sum(r["min_pair_count"] >= 50 for r in sel)
        ins = {k: sum(r["inside"][k] for r in sel) for k in QUANTITIES}
        mq = {k: float(np.mean([r["quantile"][k] for r in sel])) for k in QUANTITIES}
        lines.append(
            f"seeds {name} ({len(sel)}): Markov not rejected {ok}/{len(sel)} (bootstrap), "
            f"{ok_asym}/{len(sel)} (both asymptotic G tests); pairs >= 50: {pairs}/{len(sel)}; "
            "inside: "
            + ", ".join(f"{k} {v}/{len(sel)}" for k, v in ins.items())
            + "; mean quantile: "
            + ", ".join(f"{k} {v:.2f}" for k, v in mq.items())
        )
    pri = [r["prior"] for r in rows if r.get("prior")]
    if pri:
        better = sum(p["better"] == "support" for p in pri)
        gain = np.median([p["cv_log_score_support"] - p["cv_log_score_symmetric"] for p in pri])
        lines.append(
            f"prior: support-aware better by CV in {better}/{len(pri)} runs (median gain "
            f"{gain:.2e} nats per transition)"
        )
    med = np.median([r["cpu_s"] for r in rows])
    lines.append(f"cpu per run: median {med:.1f} s over {n} runs")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenarios", nargs="+", default=["scenarios/default.toml", "scenarios/engine.toml"]
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument(
        "--set",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="scenario overrides of every run (as mfrsim run --set)",
    )
    ap.add_argument(
        "--rows",
        nargs="+",
        default=None,
        help="print the tables from these files of rows (the JSON lines this script prints "
        "as runs finish) instead of running",
    )
    a = ap.parse_args()
    if a.rows:
        rows = [json.loads(line) for f in a.rows for line in open(f) if line.startswith("{")]
        rows = [r for r in rows if r["scenario"] in a.scenarios and r["seed"] in a.seeds]
        rows.sort(key=lambda r: (a.scenarios.index(r["scenario"]), r["seed"]))
        report(rows, a.scenarios)
        return
    jobs = [(p, s) for p in a.scenarios for s in a.seeds]
    rows = []
    with ProcessPoolExecutor(a.jobs) as ex:
        futs = [ex.submit(one, p, s, tuple(a.set)) for p, s in jobs]
        for f in as_completed(futs):
            rows.append(f.result())
            print(json.dumps(rows[-1]), flush=True)
    rows.sort(key=lambda r: (a.scenarios.index(r["scenario"]), r["seed"]))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    report(rows, a.scenarios)


def report(rows: list[dict], scenarios: list[str]) -> None:
    for p in scenarios:
        sel = [r for r in rows if r["scenario"] == p]
        if not sel:
            continue
        print(f"\n## {p}\n")
        print(table(sel))
        print()
        for line in verdict(sel):
            print(line)


if __name__ == "__main__":
    main()
