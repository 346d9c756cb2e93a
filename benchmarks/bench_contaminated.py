"""The cheap fidelity's contaminated draw (physical.contaminated_draw, LR-ANMF with low-rank
weights) and per-target SINR (physical.target_sinr): this tree's code against a baseline
revision's ``physical/contaminated.py`` and ``physical/epoch.py``, loaded from git.

    python benchmarks/bench_contaminated.py [--baseline main] [--repeats 5] [--epochs 150]

Rows: ms per draw at NM = 128, K = 256 for c = 0, 1, 2 contaminated training cells (weak
contaminants, 0 dB per element, and strong, 24 dB, whose sample spike crosses the rank
threshold), and epochs/s of the default scene's cheap exploration per detector (the engine
with the baseline's target_sinr and, one cell per call, its contaminated_draw patched
in). Paired and interleaved: each repeat times baseline then ours; medians of
``--repeats`` with the ratio. ``time.process_time``; the machine is shared (2 cores,
several agents): quote the ratios.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import physical as ph  # noqa: E402
import physical.contaminated as ours  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from bench_engine import run  # noqa: E402


def load_baseline(rev: str, name: str = "contaminated"):
    """``physical/<name>.py`` at ``rev`` as a module of the physical package."""
    src = subprocess.run(
        ["git", "show", f"{rev}:physical/{name}.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    spec = importlib.util.spec_from_loader(f"physical._{name}_baseline", loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "physical"
    sys.modules[spec.name] = mod
    exec(compile(src, f"{rev}:physical/{name}.py", "exec"), mod.__dict__)
    return mod


def _case(c: int, echo_db: float):
    s = ph.Scene(
        array=ph.ArrayConfig(n_elements=8),
        waveform=ph.WaveformConfig(n_pulses=16),
        platform=ph.PlatformConfig(velocity_mps=100.0),
        clutter=ph.ClutterConfig(gamma_db=-10.0, n_patches=90),
    )
    entry = ph.CovarianceCache(s).get(30e3, look_azimuth_deg=5.0)
    rng = np.random.default_rng(1)
    n = 128
    v = np.exp(2j * np.pi * 0.05 * np.arange(n))
    phase = rng.uniform(0, 2 * np.pi, (c, 1))  # contaminants near the target's Doppler
    E = 10 ** (echo_db / 20) * np.exp(1j * (phase + 2 * np.pi * 0.04 * np.arange(n)))
    kw = dict(
        detector="lr-anmf",
        adaptive="low-rank",
        steering=v,
        echo=0.5 * v,
        mean_signal=0.5 * v,
        training_echoes=E,
        K=256,
        rank="auto",
        fluctuation=1.0,
    )
    return entry, kw


def per_draw(mod, entry, kw, n: int = 200) -> float:
    rng = np.random.default_rng(0)
    t0 = time.process_time()
    for _ in range(n):
        mod.contaminated_draw(entry, rng=rng, **kw)
    return (time.process_time() - t0) / n


def _patched(cont, epoch):
    """Swap the engine's calls for the baseline's: its target_sinr, and its contaminated_draw
    one cell at a time (the baseline's engine loop) behind the batched interface."""

    def draws(entries, *, steering, echo, mean_signal, training_echoes, fluctuation, **kw):
        out = [
            cont.contaminated_draw(
                e, steering=v, echo=x, mean_signal=s, training_echoes=E, fluctuation=float(f), **kw
            )  # fmt: skip
            for e, v, x, s, E, f in zip(
                entries, steering, echo, mean_signal, training_echoes, fluctuation, strict=True
            )
        ]
        return ph.ContaminatedDraws(
            np.array([d.statistic for d in out]),
            np.array([d.sinr for d in out]),
            np.array([d.rank for d in out]),
        )

    saved = {"contaminated_draws": ph.contaminated_draws, "target_sinr": ph.target_sinr}
    ph.contaminated_draws, ph.target_sinr = draws, epoch.target_sinr
    return saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="main")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=150)
    ap.add_argument("--detectors", default="lr-anmf,kelly,anmf,amf")
    args = ap.parse_args()
    base = load_baseline(args.baseline)
    base_epoch = load_baseline(args.baseline, "epoch")
    for c, db in ((0, 0.0), (1, 0.0), (2, 0.0), (1, 24.0), (2, 24.0)):
        entry, kw = _case(c, db)
        t = {"baseline": [], "ours": []}
        for _ in range(args.repeats):
            t["baseline"].append(per_draw(base, entry, kw))
            t["ours"].append(per_draw(ours, entry, kw))
        b, o = (statistics.median(t[k]) for k in ("baseline", "ours"))
        print(
            f"draw c = {c}, contaminants {db:4.0f} dB: baseline {b * 1e3:.3f} ms, ours "
            f"{o * 1e3:.3f} ms, x{b / o:.2f} (spread ours {min(t['ours']) * 1e3:.3f}-"
            f"{max(t['ours']) * 1e3:.3f} ms)"
        )
    for det in args.detectors.split(","):
        eps = {"baseline": [], "ours": []}
        # untimed: fills the process's shared covariance store, which every timed run reuses
        run(det, "cheap", min(args.epochs, 20), 50, log=False)
        for _ in range(args.repeats):
            for name in eps:
                saved = _patched(base, base_epoch) if name == "baseline" else {}
                try:
                    eps[name].append(run(det, "cheap", args.epochs, 50, log=False)["eps"])
                finally:
                    for k, f in saved.items():
                        setattr(ph, k, f)
        b, o = (statistics.median(eps[k]) for k in ("baseline", "ours"))
        runs = {k: [round(x, 2) for x in v] for k, v in eps.items()}
        print(
            f"default scene, cheap {det} exploration: baseline {b:.2f} epochs/s, ours {o:.2f} "
            f"epochs/s, x{o / b:.2f} (runs {runs})"
        )


if __name__ == "__main__":
    main()
