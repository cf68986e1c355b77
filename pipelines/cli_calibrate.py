"""``kg calibrate LAB -o OUT``: lab folder -> measurements -> campaign -> calibration.json.

Parses the options, calls ``pipelines.calibration.calibrate_lab`` (the job; the bounce
protocol of the simulated bench is ``pipelines.lab_bench``) and prints the result.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipelines.lab_bench import BOUNCE_ORIENTATIONS, SIMULATORS

HELP = "calibrate the six contact parameters from a lab folder (measure, campaign, report)"
EXAMPLE = """\
kg calibrate sample_media -o out/cal --quick
kg calibrate lab1 -o out/lab1 --scheduler tcp://10.0.0.5:8786      # on a Dask cluster
kg calibrate lab1 -o out/lab1 --measurements out/lab1m/measurements.csv   # reuse kg measure
# writes out/cal/calibration.json   six parameters: value, uncertainty, interval, pinned_by_data
#        out/cal/tables/*.csv       every step's design, runs, fit, ANOVA, optimum, confirmation
#        out/cal/runs.sqlite        every simulation (a rerun resumes from it)
#        out/cal/report.html        the report"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("lab", metavar="LAB", help="lab folder holding runs.csv and the media")
    p.add_argument("-o", "--out", required=True, metavar="OUT",
                   help="output folder (created; a rerun into the same folder resumes)")
    p.add_argument("--quick", action="store_true",
                   help="the campaign's [quick] overrides: fewer levels and repeats, quick DEM "
                        "sizes")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the simulations on a Dask cluster (tcp://host:port); default: "
                        "local processes")
    p.add_argument("--campaign", metavar="FILE", default=None,
                   help="campaign file (TOML) or a packaged one by name (paper, dem, joint: "
                        "GP surrogates of all tests, MCMC posterior); default: "
                        "pipelines/data/campaign_dem.toml, the "
                        "paper's sequence with sweep ranges that bracket this DEM's responses)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core; 0: in this process)")
    p.add_argument("--measurements", metavar="CSV", default=None,
                   help="reuse kg measure's measurements.csv (its folder's trajectories.csv, "
                        "summary.csv and overlays/ are copied to OUT) instead of measuring")
    p.add_argument("--simulator", choices=SIMULATORS, default="dem",
                   help="dem: every test in kgsim (default); mixed: slope and bounces in kgsim, "
                        "pile and throw by the analytic stand-in (fast); analytic: all analytic")
    p.add_argument("--bounce-orientation", choices=BOUNCE_ORIENTATIONS, default="lab",
                   help="how simulated bounces drop the stalk: the lab's measured release tilts "
                        "(default), in-plane tilts within +/-35 deg, or random rotations")
    p.add_argument("--calibrators", default=None, metavar="LIST",
                   help="sequential, joint, gp or several, comma-separated (default: the campaign's)")
    p.add_argument("--effect", action="append", default=[], metavar="NAME[:k=v,...]",
                   help="switch a kgsim effect on in every virtual run, e.g. "
                        "quadratic_drag:cd=1.0 (what kg diagnose found missing); repeatable")
    p.add_argument("--effects", action="append", default=[], metavar="FILE",
                   help="a Python file with a user effect (EFFECT = kgsim.effects.Effect(...)) "
                        "to make available to --effect")
    p.add_argument("--confirm-until", choices=("within", "shown"), default=None,
                   help="stacking confirmation: stop when the pooled mean angle at the "
                        "calibrated set is within the tolerance of the lab's (the quick "
                        "default), or only when its 95 %% interval is (about 190 quick DEM "
                        "piles at their pile-to-pile sd of ~3 deg)")
    p.add_argument("--confirm-seeds", type=int, default=None, metavar="N",
                   help="stacking confirmation: fresh replicate piles per round")
    p.add_argument("--refine-rounds", type=int, default=None, metavar="N",
                   help="stacking confirmation: rounds after the first, at most")
    p.add_argument("--no-report", action="store_true", help="do not write report.html")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args) -> int:
    from pipelines.calibration import calibrate_lab, parse_effects, result_text

    cals = None
    if args.calibrators:
        cals = [c.strip() for c in args.calibrators.split(",") if c.strip()]
    effects = parse_effects(args.effect, args.effects)
    result, info = calibrate_lab(
        args.lab, args.out, quick=args.quick, scheduler=args.scheduler, campaign=args.campaign,
        workers=args.workers, measurements=args.measurements, simulator=args.simulator,
        bounce_orientation=args.bounce_orientation, calibrators=cals,
        progress=not args.no_progress, report=not args.no_report, effects=effects,
        confirm={"confirm_until": args.confirm_until, "confirm_seeds": args.confirm_seeds,
                 "refine_rounds": args.refine_rounds})
    print(result_text(result, info))
    out = Path(args.out)
    print(f"\nwrote {out / 'calibration.json'}, {out / 'tables'}/, {out / 'runs.sqlite'}"
          + (f"; report {info['report']}" if info["report"] else ""))
    print(f"total {info['seconds']:.0f} s (measure {info['measure_s']:.0f} s, campaign "
          f"{info['calibrate_s']:.0f} s)", file=sys.stderr)
    return 0
