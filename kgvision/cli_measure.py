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


def run(args) -> int:
    import sys
    from pathlib import Path

    import pandas as pd

    from kgvision.lab import measure_lab
    from kgvision.overlay import write_overlay

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ov = out / "overlays"

    def on_run(run, rec, details):
        if not args.no_overlays:
            write_overlay(ov / f"{run.run_id}.png", run, rec, details)

    res = measure_lab(args.lab, progress=not args.no_progress, on_run=on_run)
    res.table().to_csv(out / "measurements.csv", index=False)
    res.trajectories().to_csv(out / "trajectories.csv", index=False)
    res.summary().to_csv(out / "summary.csv", index=False)
    fails = pd.DataFrame([{"run_id": f.run_id, "message": f.message} for f in res.failures],
                         columns=["run_id", "message"])
    fails.to_csv(out / "failures.csv", index=False)
    n = len(res.records) + len(res.failures)
    print(f"measured {len(res.records)} of {n} runs -> {out}/measurements.csv")
    if res.failures:
        print(f"{len(res.failures)} run(s) could not be measured (see {out}/failures.csv):",
              file=sys.stderr)
        for f in res.failures:
            print(f"  {f.run_id}: {f.message}", file=sys.stderr)
        return 1
    return 0
