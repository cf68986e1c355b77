"""The ``kg`` command line: one program, one subcommand per job.

Each subcommand lives in its own module, which defines

* ``HELP``: one line for ``kg --help``;
* ``EXAMPLE``: an example command shown in the subcommand's help;
* ``add_arguments(parser)``: its options;
* ``run(args) -> int``: does the work, returns the exit status.

Modules are imported only when their subcommand runs, so ``kg --help`` is fast and a heavy
dependency (numba, dask) is loaded only where it is needed. A user's mistake raises
``kgvision.errors.UserError``; it is printed as one clear message with exit status 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# name -> module; the one registry of subcommands
COMMANDS: dict[str, str] = {
    "check": "kgvision.cli_check",
    "measure": "kgvision.cli_measure",
    "synth": "pipelines.cli_synth",
    "bench": "kgsim.cli_bench",
    "rsm": "pipelines.cli_rsm",
    "calibrate": "pipelines.cli_calibrate",
    "compare": "pipelines.cli_compare",
    "diagnose": "pipelines.cli_diagnose",
    "report": "pipelines.cli_report",
    "demo": "pipelines.cli_demo",
    "export": "pipelines.cli_export",
    "import": "pipelines.cli_import",
}

DESCRIPTION = """\
kgcal: DEM calibration of chopped King Grass stalk from bench-test media.

  kg check LAB                 validate a lab folder (runs.csv + media), list every problem
  kg measure LAB -o OUT        measure every run: heights, pile angles, throws, slopes
  kg synth OUT --seed 1        render a synthetic lab folder with ground truth
  kg demo -o OUT               the whole job on the embedded sample lab

Run 'kg COMMAND --help' for the options and an example of each command.
"""


def _load(name: str):
    try:
        return importlib.import_module(COMMANDS[name])
    except ModuleNotFoundError as exc:
        if exc.name == COMMANDS[name]:
            return None
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kg", description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    from pipelines import __version__
    parser.add_argument("--version", action="version", version=f"kgcal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        mod = _load(name)
        if mod is None:
            continue
        p = sub.add_parser(
            name, help=mod.HELP, description=mod.HELP,
            epilog="example:\n  " + mod.EXAMPLE.strip().replace("\n", "\n  "),
            formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
    return parser


def main(argv: list[str] | None = None) -> int:
    from kgvision.errors import UserError

    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_module", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args._module.run(args) or 0)
    except UserError as exc:
        print(f"kg {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"kg {args.command}: interrupted; finished work is kept and a rerun resumes.",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
