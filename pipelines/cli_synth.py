"""``kg synth OUT``: render a synthetic lab folder (runs.csv, media, truth.csv).

The closed-form lab is kgvision's (``kgvision.cli_synth``: its options, ``kgvision.synth``);
``--from-dem`` and ``--hidden`` make the lab's trials in the DEM and render them
(``pipelines.render_lab``), which only a pipeline may do: kgvision does not import the
simulator.
"""
from __future__ import annotations

import argparse

from kgvision import cli_synth as V
from kgvision.errors import UserError

HELP = V.HELP
EXAMPLE = V.EXAMPLE + """
kg synth out/demlab --from-dem --quick       # a lab the DEM made (truth.csv: the DEM's values)
kg synth out/hidden --hidden quadratic_drag:cd=1.0 --small   # with an effect, not named"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    V.add_arguments(p)
    p.add_argument("--hidden", metavar="EFFECT[:k=v,...]", default=None,
                   help="a lab made by the DEM with this kgsim effect switched on (throws at "
                        "several rpm, bounces from 100-600 mm); nothing in the folder names it; "
                        "'none' for the baseline model (see pipelines.render_lab.hidden)")
    p.add_argument("--from-dem", action="store_true",
                   help="simulate the tests in the DEM (kgsim.experiments) and render them; "
                        "truth.csv holds the DEM's own values (pipelines.render_lab.from_dem); "
                        "the default --tests add the rolling onset (roll)")
    p.add_argument("--quick", action="store_true",
                   help="with --from-dem: quick sizes (a few runs, about a minute each)")
    p.add_argument("--params", metavar="FILE", default=None,
                   help="with --from-dem: JSON file of contact parameters (default: the "
                        "paper's calibrated set)")


def run(args) -> int:
    if args.hidden is not None:
        return _run_hidden(args, V.out_folder(args))
    if args.from_dem:
        return _run_from_dem(args, V.out_folder(args))
    if args.quick or args.params:
        V.out_folder(args)
        raise UserError("--quick and --params go with --from-dem")
    return V.run(args)


def _run_from_dem(args, out) -> int:
    """``kg synth OUT --from-dem [--tests ...] [--quick] [--params FILE] [--seed N]``."""
    from pipelines.render_lab.from_dem import ALL_TESTS, write_dem_lab

    tests = tuple(t.strip() for t in str(args.tests).split(",") if t.strip())
    if set(tests) == set(V.TESTS):
        # the default --tests (kgvision's four): a DEM-made lab carries the rolling onset too
        tests = tests + ("roll",)
    bad = [t for t in tests if t not in ALL_TESTS]
    if bad or not tests:
        raise UserError(f"--tests: unknown test(s) {', '.join(bad) or '(none given)'}; "
                        f"expected a comma-separated subset of {', '.join(ALL_TESTS)}")
    repeats = 1 if args.quick else int(args.runs_per_condition or 1)
    truth = write_dem_lab(out, tests, quick=args.quick, params=args.params, seed=args.seed,
                          repeats=repeats)
    print(f"wrote {len(truth)} DEM runs to {out} (runs.csv, media, truth.csv with the DEM's "
          f"values, dem_params.json with the parameters)")
    return 0


def _run_hidden(args, out) -> int:
    """``kg synth OUT --hidden EFFECT[:k=v,...] [--tests throw,bounce] [--small]``."""
    from pipelines.render_lab.hidden import write_hidden_lab

    tests = tuple(t.strip() for t in args.tests.split(",") if t.strip())
    if set(tests) >= {"bounce", "pile", "throw", "slope"}:
        tests = ("throw", "bounce")                # the default --tests: what a hidden lab holds
    k = args.runs_per_condition
    if k < 1:
        raise UserError(f"--runs-per-condition: expected a positive integer, got {k}")
    kw = ({"throws_per_rpm": 2, "bounces_per_height": 1} if args.small else
          {"throws_per_rpm": k, "bounces_per_height": k})
    if args.small and {"throw", "bounce"} <= set(tests):
        kw["heights"] = (100, 350, 600)             # both tests in about a megabyte
    truth, spec = write_hidden_lab(out, args.hidden, tests, seed=args.seed, **kw)
    print(f"wrote {len(truth)} runs to {out} (runs.csv, media, truth.csv); the hidden effect "
          f"({spec.label()}) is not named in the folder")
    return 0
