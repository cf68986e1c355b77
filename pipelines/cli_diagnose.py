"""``kg diagnose LAB --params calibration.json -o OUT``: which physical effect is missing.

Parses the options, calls ``pipelines.diagnosis.diagnose_folder`` (what it fits and writes
is described there) and prints the verdict and the ranked candidates.
"""
from __future__ import annotations

HELP = "find the physical effect the model is missing (ranked candidates, BIC, LR test)"
EXAMPLE = """\
kg diagnose sample_media/hidden_1 --params calibration.json -o out/drag
kg diagnose LAB --params calibration.json -o OUT --candidates quadratic_drag,linear_drag
kg diagnose LAB --params calibration.json -o OUT --effects my_effect.py"""


def add_arguments(p) -> None:
    from pipelines.cli_compare import add_model_arguments
    add_model_arguments(p, "lab folder (runs.csv + media); any subset of tests")
    p.add_argument("--effects", action="append", default=[], metavar="FILE",
                   help="a Python file with a user effect (EFFECT = kgsim.effects.Effect(...)); "
                        "it becomes a candidate too (repeatable)")
    p.add_argument("--air-grid", action="append", default=[], metavar="CSV",
                   help="an air-flow field exported from CFD on a regular x-z grid (columns x, z,"
                        " u, w in m and m/s, origin at the outlet): adds the candidate "
                        "'air_grid' (drag relative to that flow, its scale fitted)")
    p.add_argument("--candidates", default=None, metavar="A,B",
                   help="only these candidates (default: the whole library)")
    p.add_argument("--alpha", type=float, default=0.01,
                   help="level of the likelihood-ratio test an effect must pass (default 0.01)")
    p.add_argument("--no-report", action="store_true", help="do not write OUT/report.html")


def run(args) -> int:
    from pipelines.diagnosis import diagnose_folder, ranking_lines

    names = None
    if args.candidates:
        names = [s.strip() for s in args.candidates.split(",") if s.strip()]
    d, model, rep = diagnose_folder(args.lab, args.params, args.out, effect_files=args.effects,
                                    air_grids=args.air_grid, candidates=names, alpha=args.alpha,
                                    report=not args.no_report,
                                    progress=lambda s: print("  " + s, flush=True))
    print("\n".join(ranking_lines(d, model, rep)))
    return 0
