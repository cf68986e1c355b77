"""``kg synth``: render a synthetic lab folder (runs.csv, media, truth.csv).

The command builds a list of run specs and hands it to ``kgvision.synth.write_lab``. Labs
whose specs come from the DEM (``--from-dem``, ``--hidden``) are a pipeline across the layers:
``pipelines.cli_synth`` (the ``kg synth`` command) adds those options to these and calls
``pipelines.render_lab``.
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


def out_folder(args):
    """``OUT`` as a Path, checked: a folder (or missing) without a runs.csv unless --force."""
    from pathlib import Path

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder; give a folder to write the lab into")
    if (out / "runs.csv").exists() and not args.force:
        raise UserError(f"{out / 'runs.csv'}: already exists; pass --force to overwrite the lab")
    return out


def run(args) -> int:
    from kgvision.synth import write_lab

    out = out_folder(args)
    runs = build_runs(args)
    truth = write_lab(out, runs, seed=args.seed, progress=True)
    print(f"wrote {len(runs)} runs to {out} (runs.csv, media, truth.csv with "
          f"{len(truth.columns) - 1} truth columns)")
    return 0
