"""``kg measure LAB -o OUT``: measure every run of a lab folder."""
from __future__ import annotations

HELP = "measure every run of a lab folder: bounce heights, pile angles, throws, slopes"
EXAMPLE = """\
kg measure sample_media -o out/sample
# writes out/sample/measurements.csv   one row per run: conditions, values, <value>_u, flags
#                                      (a runs.csv column named like a measured value, e.g.
#                                      slope angle_deg, is kept as angle_deg_instrument)
#        out/sample/trajectories.csv   long format: height-time, throw points, plate angle
#        out/sample/summary.csv        mean, std, n per test and condition
#                                      (condition: surface=steel;release_height_mm=350)
#        out/sample/failures.csv       runs that could not be measured, and why
#        out/sample/overlays/<run_id>.png   what was detected, drawn on the media
# exit status: 0 all runs measured, 1 some runs failed (listed; the others are measured),
#              2 the folder has problems (see 'kg check')"""


def add_arguments(parser):
    parser.add_argument("lab", metavar="LAB", help="lab folder holding runs.csv and the media")
    parser.add_argument("-o", "--out", required=True, metavar="OUT",
                        help="output folder (created; existing files are overwritten)")
    parser.add_argument("--no-overlays", action="store_true", help="skip the overlay PNGs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--workers", type=int, default=1, metavar="N",
                        help="runs measured at once in worker processes (default 1; the same "
                             "files either way)")


def run(args) -> int:
    from pathlib import Path

    from kgvision.lab import print_measured, write_measurements

    out = Path(args.out)
    res = write_measurements(args.lab, out, overlays=not args.no_overlays,
                             progress=not args.no_progress, workers=max(1, args.workers))
    return print_measured(res, out)
