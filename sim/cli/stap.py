"""`mfrsim stap [SCENARIO] --out DIR [--range-km R] [--look-deg A] [--mode NAME]`: the STAP
plots of one ring of a scenario without a run (issue 18.4; docs/physical.md).

SINR loss against Doppler of the optimal, SMI (Monte Carlo with the RMB expectation) and
low-rank processors, the ring's MVDR angle–Doppler spectrum and R_u's eigen-spectrum, from
the R_u the run's dwells use (:mod:`sim.analysis.stap`); writes ``DIR/stap_sinr_loss.png``,
``DIR/stap_spectrum.png`` and ``DIR/stap.json``. A few seconds at NM = 128.

Exit codes: 0 done; 2 bad input (a flag's value out of range, a bad scenario, a non-empty
``--out`` without ``--force``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # effective if numpy is not loaded yet

from sim.cli.args import add_force_argument, int_range
from sim.cli.outdir import StagedOutput
from sim.errors import EXIT_OK, InputError  # noqa: E402
from sim.scenario.io import add_scenario_arguments, scenario_from_args

HELP = "STAP plots of one ring: SINR loss vs Doppler (optimal, SMI, low rank) and its spectrum"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument(
        "-o",
        "--out",
        type=Path,
        required=True,
        help="output directory; a non-empty one is refused unless --force",
    )
    add_force_argument(parser)
    parser.add_argument(
        "--range-km",
        type=float,
        default=None,
        metavar="R",
        help="slant range of the clutter ring (km; default: the first target's at t = 0)",
    )
    parser.add_argument(
        "--look-deg",
        type=float,
        default=None,
        metavar="A",
        help="array azimuth of the look, from broadside (deg, inside radar.scan_sector_deg; "
        "default: the first target's at t = 0)",
    )
    parser.add_argument(
        "--mode",
        default=None,
        metavar="ACTION",
        help="the mode (action) whose pulses, power and aperture the dwell has "
        "(default: the first of control.actions)",
    )
    parser.add_argument(
        "--jammers",
        choices=("on", "off"),
        default="on",
        help="every jammer of the scenario on (default) or none",
    )
    parser.add_argument(
        "--draws",
        type=int_range(2, 100_000),
        default=40,
        metavar="N",
        help="Monte Carlo draws of K training snapshots for SMI and low rank (default 40)",
    )


def _check(args: argparse.Namespace, scn) -> tuple[float | None, str | None]:
    from sim.analysis import stap

    names = list(scn.control.actions)
    if args.mode is not None and args.mode not in names:
        raise InputError(f"--mode {args.mode!r}: not an action of the scenario {names}")
    range_m = None
    if args.range_km is not None:
        lo, hi = stap.ring_limits_m(scn)
        range_m = 1e3 * args.range_km
        if not (math.isfinite(range_m) and lo < range_m <= hi):
            raise InputError(
                f"--range-km {args.range_km:g}: the ring must lie beyond the platform's "
                f"altitude {lo / 1e3:g} km and within the radar horizon {hi / 1e3:.1f} km"
            )
    if args.look_deg is not None:
        s_lo, s_hi = scn.radar.scan_sector_deg
        if not (math.isfinite(args.look_deg) and s_lo <= args.look_deg <= s_hi):
            raise InputError(
                f"--look-deg {args.look_deg:g}: outside the scan sector "
                f"radar.scan_sector_deg = [{s_lo:g}, {s_hi:g}] deg"
            )
    return range_m, args.mode


def run(args: argparse.Namespace) -> int:
    scn = scenario_from_args(args)
    range_m, mode = _check(args, scn)
    stage = StagedOutput(args.out, force=args.force, inputs=[args.scenario], what="stap")
    from sim.analysis.stap_plots import write_stap

    try:
        files = write_stap(
            scn,
            stage.path,
            range_m=range_m,
            look_deg=args.look_deg,
            mode=mode,
            jammers=args.jammers == "on",
            n_draws=args.draws,
        )
        info = json.loads(files[-1].read_text())
    except BaseException:
        stage.keep("stap")
        raise
    stage.commit()
    opt = info["optimal"]
    print(
        f"{info['scenario']} {info['mode']}: ring {info['range_m'] / 1e3:.2f} km, look "
        f"{info['look_deg']:.2f} deg (spatial frequency {info['look_spatial_freq']:.4f}), "
        f"NM = {info['NM']}, K = {info['K']}, jammers {args.jammers}"
    )
    print(
        f"optimal SINR loss: notch {opt['min_loss_db']:.1f} dB at omega = "
        f"{opt['doppler_of_min']:.3f} (mainbeam clutter {info['clutter_doppler']:.3f}), "
        f"best {opt['max_loss_db']:.2f} dB"
    )
    if "smi" in info:
        s = info["smi"]
        print(
            f"SMI over {info['n_draws']} draws: mean loss / optimal {s['mean_ratio']:.4f} "
            f"(s.e. {s['mean_ratio_std_error']:.4f}); RMB (K+2-NM)/(K+1) = "
            f"{s['rmb_expected_ratio']:.4f}"
        )
    lr = info["low_rank"]
    print(
        f"low rank ({info['rank_rule']}): ranks {min(lr['ranks'])}-{max(lr['ranks'])}, mean "
        f"loss / optimal {lr['mean_ratio_to_optimal']:.4f}; Brennan "
        f"{info['spectrum']['brennan_rank']}, clairvoyant {lr['clairvoyant_rank']}"
    )
    print(f"-> {args.out}: " + ", ".join(p.name for p in files))
    return EXIT_OK
