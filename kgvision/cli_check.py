"""``kg check LAB``: validate a lab folder without measuring it."""
from __future__ import annotations

HELP = "validate a lab folder (runs.csv + media) and list every problem at once"
EXAMPLE = """\
kg check sample_media
# exit status: 0 the folder is clean, 2 problems were found (each names file, row, column)"""


def add_arguments(parser):
    parser.add_argument("lab", metavar="LAB", help="lab folder holding runs.csv and the media")


def run(args) -> int:
    from kgvision.io import check_lab, read_manifest

    problems = check_lab(args.lab)
    if problems:
        print(f"{args.lab}: {len(problems)} problem(s)")
        for p in problems:
            print(f"  {p}")
        return 2
    runs = read_manifest(args.lab)
    counts = {}
    for r in runs:
        counts[r.test] = counts.get(r.test, 0) + 1
    print(f"{args.lab}: OK, {len(runs)} runs ("
          + ", ".join(f"{n} {t}" for t, n in counts.items()) + ")")
    return 0
