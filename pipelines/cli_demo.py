"""``kg demo -o OUT``: the whole job on the embedded sample lab, for a newcomer.

Parses the options and calls ``pipelines.demo.run_demo`` (the stages, the sample and
``--tiny`` are described there), which prints each stage as it runs.
"""
from __future__ import annotations

import argparse

HELP = ("the whole job on the embedded sample lab: measure, calibrate, verify, compare, "
        "diagnose, report")
EXAMPLE = """\
kg demo -o out/demo                       # the DEM-made sample, every test in the DEM
kg demo -o out/demo --calibrator joint    # the joint GP campaign instead of the paper's
kg demo -o out/demo --tiny                # the plumbing on two runs, about half a minute
kg demo -o out/vis --lab sample_media --simulator mixed   # the vision-synth sample"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--lab", default=None, metavar="LAB",
                   help="lab folder (default: the embedded DEM-made sample_media/dem/)")
    p.add_argument("--simulator", default="dem", choices=("dem", "mixed", "analytic"),
                   help="dem (default): every virtual test in the DEM; mixed: slope and "
                        "bounces in the DEM, pile and throw by the analytic stand-in; "
                        "analytic: every run by the stand-in")
    p.add_argument("--tiny", action="store_true",
                   help="two runs of the lab (a steel bounce and a slope video; with --lab, "
                        "its first steel bounce and first slope run): the plumbing in about "
                        "half a minute")
    from pipelines.demo import CALIBRATORS, DEFAULT_CALIBRATOR
    p.add_argument("--calibrator", default=DEFAULT_CALIBRATOR, choices=tuple(CALIBRATORS),
                   help="joint: Gaussian-process surrogates of every bench and the posterior "
                        "of all six at once; paper: the paper's sequential campaign "
                        f"(default: {DEFAULT_CALIBRATOR}; --tiny always runs the sequential "
                        "one)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args) -> int:
    from pipelines.demo import run_demo

    run_demo(args.out, lab=args.lab, tiny=args.tiny, simulator=args.simulator,
             workers=args.workers, progress=not args.no_progress,
             calibrator=args.calibrator)
    return 0
