"""``kg compare LAB --params calibration.json -o OUT``: the model beside the measurement.

Parses the options, calls ``pipelines.comparison.compare_folder`` (what it measures,
predicts and writes is described there) and prints the table's summary and the ledger.
"""
from __future__ import annotations

HELP = "compare the model with a lab folder: table, flags, residual trends, plots, ledger"
EXAMPLE = """\
kg compare sample_media/hidden_1 --params calibration.json -o out/drag
kg compare LAB --params calibration_with_drag.json -o out/drag     # a second version: the
                                                                    # ledger shows both"""


def add_model_arguments(p, lab_help: str = "lab folder (runs.csv + media)") -> None:
    """LAB, --params and -o: what kg compare and kg diagnose both take."""
    p.add_argument("lab", metavar="LAB", help=lab_help)
    p.add_argument("--params", required=True, metavar="FILE",
                   help="calibration.json: {\"parameters\": {name: {\"value\": x}}, "
                        "\"effects\": {name: {param: value}}} or a flat {name: value}")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder")


def add_arguments(p) -> None:
    add_model_arguments(p)
    p.add_argument("--effects", action="append", default=[], metavar="FILE",
                   help="a Python file with a user effect the calibration file switches on")
    p.add_argument("--ledger", default=None, metavar="FILE",
                   help="ledger file to append to (default OUT/ledger.csv)")
    p.add_argument("--label", default=None, help="a name for this model version in the ledger")
    p.add_argument("--alpha", type=float, default=0.01,
                   help="level of the two-sided flag (default 0.01)")
    p.add_argument("--no-report", action="store_true", help="do not write OUT/report.html")


def run(args) -> int:
    from pipelines.comparison import compare_folder, summary_lines

    c = compare_folder(args.lab, args.params, args.out, effect_files=args.effects,
                       ledger=args.ledger, label=args.label, alpha=args.alpha,
                       report=not args.no_report)
    print("\n".join(summary_lines(c, args.alpha)))
    return 0
