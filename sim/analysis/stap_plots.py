r"""The STAP plots of a scenario's ring (issue 18.4), written by ``mfrsim stap`` and
``mfrsim run``: ``stap_sinr_loss.png``, ``stap_spectrum.png`` and the numbers behind them
in ``stap.json``. The curves are :mod:`sim.analysis.stap`'s; conventions :mod:`sim.plotting`.

* ``stap_sinr_loss.png`` — SINR loss L(omega) (dB; 0 dB = a target in white noise) against
  normalised Doppler omega (cycles/pulse; radial velocity in m/s on the top axis) with the
  receive beam on the look: the optimal processor (and, with jammers, the optimal one with
  them off), SMI's Monte Carlo mean with its 10-90 % band and the Reed-Mallett-Brennan
  expectation (K + 2 - NM)/(K + 1) x optimal, the low-rank processor with the scenario's
  rank rule (mean and band) and the clairvoyant eigencanceler; the mainbeam clutter
  Doppler of the look marked (the notch).
* ``stap_spectrum.png`` — the ring's MVDR angle–Doppler spectrum (dB re the white-noise
  level sigma^2/NM, colour bar labelled) against spatial frequency vartheta
  (cycles/element; azimuth at the ring's depression in deg on the top axis) and omega, with
  the clutter ridge of the ring, the look and the jammers; beside it R_u's eigenvalues
  (dB re noise) with Brennan's rank and the large-K estimated rank.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import physical
from sim.analysis import stap
from sim.analysis.seeds import stap_stream
from sim.jsonio import write_json
from sim.plotting import save, subplots

#: what the commands write
STAP_FILES = ("stap_sinr_loss.png", "stap_spectrum.png", "stap.json")


def _db(x):
    return 10.0 * np.log10(np.maximum(np.asarray(x, dtype=float), 1e-30))


def _where(view: stap.StapView) -> str:
    jam = (
        "jammers on: " + ", ".join(f"{j:g} dB at {a:g}\u00b0" for a, j in view.jammers)
        if view.jammers
        else "no jammer on"
    )
    return (
        f"{view.scenario}, {view.mode}: ring {view.range_m / 1e3:.2f} km, look "
        f"{view.look_deg:.1f}\u00b0, NM = {view.n}, K = {view.K}; {jam}"
    )


def _velocity_axis(ax, scene: physical.Scene) -> None:
    per_mps = float(physical.radial_velocity_to_doppler(scene, 1.0))  # omega per m/s
    top = ax.secondary_xaxis("top", functions=(lambda w: w / per_mps, lambda v: v * per_mps))
    top.set_xlabel("radial velocity (m/s)", fontsize=8)
    top.tick_params(labelsize=7)


def _mc(ax, d, draws, color, label):
    lo, hi = np.quantile(draws, stap.BAND, axis=0)
    ax.fill_between(d, _db(lo), _db(hi), color=color, alpha=0.18, lw=0)
    ax.plot(d, _db(draws.mean(axis=0)), color=color, lw=1.3, label=label)


def plot_sinr_loss(
    view: stap.StapView,
    curves: stap.SinrLossCurves,
    path: Path,
    *,
    jammers_off: np.ndarray | None = None,
) -> Path:
    """``stap_sinr_loss.png`` (module doc); ``jammers_off``: the optimal loss with the
    jammers off, drawn as a reference when the view has jammers."""
    d = curves.doppler
    fig, ax = subplots(figsize=(9.5, 6.0))
    n_draws = curves.low_rank.shape[0]
    band = f"{100 * stap.BAND[0]:.0f}-{100 * stap.BAND[1]:.0f} %"
    if jammers_off is not None:
        ax.plot(d, _db(jammers_off), color="0.6", lw=1.0, ls="--", label="optimal, jammers off")
    ax.plot(d, _db(curves.optimal), color="k", lw=1.6, label="optimal  $R_u^{-1}v$")
    if curves.smi is not None:
        _mc(ax, d, curves.smi, "C0", f"SMI, mean of {n_draws} draws ({band} band)")
        rmb = curves.rmb * curves.optimal
        ax.plot(
            d,
            _db(rmb),
            color="C0",
            lw=1.0,
            ls="--",
            label=f"RMB expectation (K+2\u2212NM)/(K+1) \u00d7 optimal ({_db(curves.rmb):.2f} dB)",
        )
    if curves.loaded is not None:
        _mc(ax, d, curves.loaded, "C2", f"loaded SMI (\u03b4 = {view.loading:g}), mean ({band})")
    r = curves.low_rank_ranks
    if view.rank != "auto":
        rule = f"rank {int(view.rank)}"
    elif r.min() == r.max():
        rule = f"rank estimated per draw: {r.min()} in every draw"
    else:
        rule = f"rank estimated per draw: {r.min()}\u2013{r.max()}"
    _mc(ax, d, curves.low_rank, "C3", f"low rank ({rule}), mean ({band})")
    ax.plot(
        d,
        _db(curves.clairvoyant_low_rank),
        color="C3",
        lw=1.0,
        ls=":",
        label=f"low rank on the true subspace (rank {curves.clairvoyant_rank})",
    )
    if view.scene.clutter is not None:
        ax.axvline(
            view.clutter_doppler,
            color="0.4",
            lw=0.8,
            ls="-.",
            label=f"mainbeam clutter Doppler \u03c9_c = {view.clutter_doppler:.3f}",
        )
    means = [curves.optimal, curves.clairvoyant_low_rank, curves.low_rank.mean(axis=0)]
    lo = float(min(np.min(_db(m)) for m in means))
    ax.set_ylim(max(lo - 3.0, -80.0), 3.0)  # an exact null would be -inf: floor at -80 dB
    ax.set_xlim(d[0], d[-1])
    ax.axhline(0.0, color="0.85", lw=0.6, zorder=0)
    ax.set_xlabel("normalised Doppler \u03c9 = f_D / f_r (cycles/pulse)")
    ax.set_ylabel("SINR loss L = SINR / SINR_noise-only (dB)")
    ax.set_title(_where(view), fontsize=8)
    _velocity_axis(ax, view.scene)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=7, ncol=2, frameon=False)
    return save(fig, path)


def plot_spectrum(view: stap.StapView, ring: stap.RingSpectrum, path: Path) -> Path:
    """``stap_spectrum.png`` (module doc)."""
    spec = ring.spectrum
    level = spec.power_db + 10.0 * math.log10(view.n)  # dB re the white-noise level
    fig, (ax, ax_e) = subplots(
        1, 2, figsize=(11, 4.8), layout="constrained", gridspec_kw={"width_ratios": [1.45, 1]}
    )
    top = float(level.max())
    im = ax.pcolormesh(
        spec.spatial_freq,
        spec.doppler,
        level,
        shading="nearest",
        cmap="viridis",
        vmin=max(top - 50.0, float(level.min())),
        vmax=top,
    )
    cb = fig.colorbar(im, ax=ax, fraction=0.05, pad=0.02)
    cb.set_label("MVDR power (dB re noise level \u03c3\u00b2/NM)", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    if view.scene.clutter is not None:
        th, om = stap.clutter_ridge(view)
        ax.plot(th, om, color="w", lw=0.7, ls="--", alpha=0.8, label="clutter ridge of the ring")
    ax.axvline(view.look_spatial_freq, color="C1", lw=1.0, ls=":", label="look")
    tj = stap.jammer_spatial_freqs(view)
    if tj.size:  # markers on the top edge: a line would hide the jammer's own column
        ax.plot(
            tj,
            np.full(tj.size, spec.doppler[-1]),
            "mv",
            ms=8,
            clip_on=False,
            label="jammer direction",
        )
    ax.set_xlim(spec.spatial_freq[0], spec.spatial_freq[-1])
    ax.set_ylim(spec.doppler[0], spec.doppler[-1])
    ax.set_xlabel("spatial frequency \u03d1 = (d/\u03bb) cos\u03b8 sin\u03c6 (cycles/element)")
    ax.set_ylabel("normalised Doppler \u03c9 (cycles/pulse)")
    ax.set_title("angle\u2013Doppler spectrum (MVDR) of R_u", fontsize=9)
    ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
    per_sin = float(physical.spatial_frequency(view.scene, math.pi / 2, view.elevation_rad))

    def to_az(t):
        return np.degrees(np.arcsin(np.clip(np.asarray(t, float) / per_sin, -1.0, 1.0)))

    def to_th(a):
        return per_sin * np.sin(np.radians(a))

    sec = ax.secondary_xaxis("top", functions=(to_az, to_th))
    sec.set_xticks([-60, -30, -15, 0, 15, 30, 60])
    sec.set_xlabel(
        f"azimuth at the ring's depression {-math.degrees(view.elevation_rad):.1f}\u00b0 (deg)",
        fontsize=8,
    )
    sec.tick_params(labelsize=7)
    lam = ring.eigenvalues
    idx = np.arange(1, lam.size + 1)
    ax_e.plot(idx, _db(lam), "k.-", ms=3, lw=0.6, label="eigenvalues of R_u")
    ax_e.axvline(
        ring.brennan_rank + 0.5,
        color="C0",
        ls="--",
        lw=1.0,
        label=f"Brennan N + \u03b2(M\u22121) = {ring.brennan_rank} "
        f"(\u03b2 = {view.scene.beta:.2f})",
    )
    ax_e.axvline(
        ring.estimated_rank + 0.5,
        color="C3",
        ls=":",
        lw=1.2,
        label=f"estimated rank at K = {view.K}: {ring.estimated_rank}",
    )
    if view.rank != "auto":
        ax_e.axvline(
            int(view.rank) + 0.5, color="C2", lw=1.0, label=f"scenario's rank {int(view.rank)}"
        )
    ax_e.axhline(0.0, color="0.8", lw=0.6, zorder=0)
    ax_e.set_xlabel("eigenvalue index i (1 = largest)")
    ax_e.set_ylabel("eigenvalue \u03bb_i (dB re noise)")
    ax_e.set_xscale("log")
    ax_e.set_title("eigen-spectrum of R_u", fontsize=9)
    ax_e.legend(loc="lower left", fontsize=7)
    fig.suptitle(_where(view), fontsize=8)
    return save(fig, path, tight=False)


def write_stap(
    scenario,
    out_dir: str | Path,
    *,
    range_m: float | None = None,
    look_deg: float | None = None,
    mode: str | None = None,
    jammers: bool = True,
    seed: int | None = None,
    n_draws: int = 40,
) -> list[Path]:
    """Compute and write :data:`STAP_FILES` into ``out_dir`` (:func:`stap.stap_view` for the
    arguments; ``seed`` defaults to the scenario's ``run.seed``; the draws come from
    :func:`sim.analysis.seeds.stap_stream`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    view = stap.stap_view(scenario, range_m=range_m, look_deg=look_deg, mode=mode, jammers=jammers)
    rng = stap_stream(scenario.run.seed if seed is None else seed)
    curves = stap.sinr_loss_curves(view, rng=rng, n_draws=n_draws)
    off = None
    if view.jammers:
        quiet = stap.stap_view(
            scenario, range_m=view.range_m, look_deg=view.look_deg, mode=view.mode, jammers=False
        )
        V = physical.steering_vector(
            quiet.look_spatial_freq,
            curves.doppler,
            n_elements=quiet.scene.n_elements,
            n_pulses=quiet.scene.n_pulses,
        )
        off = physical.sinr_loss(quiet.entry.covariance, V)
    ring = stap.ring_spectrum(view)
    info = stap.summary(view, curves, ring)
    info["seed"] = int(scenario.run.seed if seed is None else seed)
    if off is not None:
        info["optimal_jammers_off"] = {"max_loss_db": float(_db(off.max()))}
    return [
        plot_sinr_loss(view, curves, out / STAP_FILES[0], jammers_off=off),
        plot_spectrum(view, ring, out / STAP_FILES[1]),
        write_json(out / STAP_FILES[2], info),
    ]
