"""``kg synth``: render a synthetic lab folder (runs.csv, media, truth.csv).

The command builds a list of run specs and hands it to ``kgvision.synth.write_lab``;
options that change where the specs come from (a DEM, a parameter file, a hidden effect)
plug in as further spec builders in ``build_runs``.
"""
from __future__ import annotations

import argparse

from kgvision.errors import UserError

HELP = "render a synthetic lab folder with ground truth (runs.csv, media, truth.csv)"
EXAMPLE = """\
kg synth out/lab --tests bounce,pile,throw,slope --seed 1 --runs-per-condition 3
kg synth sample_media --seed 1 --small      # the small embedded sample lab"""

TESTS = ("bounce", "pile", "throw", "slope")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("out", metavar="OUT", help="lab folder to write (created if missing)")
    p.add_argument("--tests", default=",".join(TESTS),
                   help="comma-separated tests to include (default: all four)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice")
    p.add_argument("--runs-per-condition", type=int, default=3, metavar="K",
                   help="trials per condition (default 3; ignored with --small)")
    p.add_argument("--small", action="store_true",
                   help="a few runs per test with compressed media (the sample_media set)")
    p.add_argument("--force", action="store_true",
                   help="write into OUT even if it already holds a runs.csv")
    p.add_argument("--hidden", metavar="EFFECT[:k=v,...]", default=None,
                   help="a lab made by the DEM with this kgsim effect switched on (throws at "
                        "several rpm, bounces from 100-600 mm); nothing in the folder names it; "
                        "'none' for the baseline model (see pipelines.render_lab.hidden)")
    p.add_argument("--from-dem", action="store_true",
                   help="simulate the tests in the DEM (kgsim.experiments) and render them; "
                        "truth.csv holds the DEM's own values (pipelines.render_lab.from_dem)")
    p.add_argument("--quick", action="store_true",
                   help="with --from-dem: quick sizes (a few runs, about a minute each)")
    p.add_argument("--params", metavar="FILE", default=None,
                   help="with --from-dem: JSON file of contact parameters (default: the "
                        "paper's calibrated set)")


def parse_tests(text: str) -> tuple:
    tests = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [t for t in tests if t not in TESTS]
    if bad or not tests:
        raise UserError(f"--tests: unknown test(s) {', '.join(bad) or '(none given)'}; "
                        f"expected a comma-separated subset of {', '.join(TESTS)}")
    return tests


def build_runs(args) -> list:
    """The run specs for the options given (the default campaign of the paper's conditions)."""
    from kgvision.synth import default_campaign

    if args.runs_per_condition < 1:
        raise UserError(f"--runs-per-condition: expected a positive integer, got "
                        f"{args.runs_per_condition}")
    return default_campaign(parse_tests(args.tests), args.runs_per_condition, args.seed,
                            small=args.small)


def run(args) -> int:
    from pathlib import Path

    from kgvision.synth import write_lab

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder; give a folder to write the lab into")
    if (out / "runs.csv").exists() and not args.force:
        raise UserError(f"{out / 'runs.csv'}: already exists; pass --force to overwrite the lab")
    if getattr(args, "hidden", None) is not None:
        from pipelines.render_lab.hidden import run_cli
        return run_cli(args, out)
    if getattr(args, "from_dem", False):
        from pipelines.render_lab.from_dem import run_cli as run_dem
        return run_dem(args, out)
    if getattr(args, "quick", False) or getattr(args, "params", None):
        raise UserError("--quick and --params go with --from-dem")
    runs = build_runs(args)
    truth = write_lab(out, runs, seed=args.seed, progress=True)
    print(f"wrote {len(runs)} runs to {out} (runs.csv, media, truth.csv with "
          f"{len(truth.columns) - 1} truth columns)")
    return 0
