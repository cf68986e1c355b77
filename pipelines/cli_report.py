"""``kg report OUT``: write OUT/report.html from the artifacts in OUT."""
from __future__ import annotations

import sys
from pathlib import Path

HELP = "write OUT/report.html (self-contained, printable) and its tables as CSV"
EXAMPLE = """\
kg report out/sample                 # after kg measure / calibrate / compare / diagnose -o out/sample
kg report out/example --example      # write an example folder first, then its report
"""


def add_arguments(parser) -> None:
    parser.add_argument("out", metavar="OUT", type=Path,
                        help="output folder of kg measure, calibrate, compare or diagnose; "
                             "the report is written to OUT/report.html, its tables to "
                             "OUT/report_tables/*.csv")
    parser.add_argument("--example", action="store_true",
                        help="first fill OUT with an example set of artifacts (invented lab "
                             "values, the paper's calibration numbers), to see every section")


def run(args) -> int:
    from pipelines.api import report

    out: Path = args.out
    rep = report(out, example=args.example)
    path = out / "report.html"
    seen = set()
    for s in rep.sections:
        if s.status == "missing":
            print(f"kg report: section '{s.title}' left out: {', '.join(s.missing)} not in "
                  f"{out}", file=sys.stderr)
        for p in s.problems:
            if p not in seen:
                seen.add(p)
                print(f"kg report: warning: {p}", file=sys.stderr)
    print(f"report: {path} ({len(rep.sections) - len(rep.missing_sections)} of "
          f"{len(rep.sections)} sections; {len(rep.tables)} tables in "
          f"{path.parent / 'report_tables'})")
    return 0
