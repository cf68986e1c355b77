"""``kg export CAL/calibration.json --to liggghts|yade|edem -o DIR``: the calibrated set in
another DEM code's words (pipelines.export; docs/export.md)."""
from __future__ import annotations

HELP = "write a calibration for LIGGGHTS, Yade or EDEM (materials, templates, bench decks)"
EXAMPLE = """\
kg export out/demo/calibration.json --to liggghts -o out/liggghts
cd out/liggghts && liggghts -in bounce.in -var TILT 15      # run the exported bounce
kg export out/demo/calibration.json --to edem -o out/edem   # interaction table + how-to page"""


def add_arguments(p) -> None:
    from pipelines.export import TARGETS
    p.add_argument("calibration", help="calibration.json (kg calibrate, kg demo or kg import)")
    p.add_argument("--to", required=True, choices=TARGETS, help="the target code")
    p.add_argument("-o", "--out", required=True, help="folder to write the files into")


def run(args) -> int:
    from pipelines.export import export
    written = export(args.calibration, args.to, args.out)
    print(f"wrote {len(written)} files for {args.to} into {args.out}:")
    for p in written[:12]:
        print(f"  {p}")
    if len(written) > 12:
        print(f"  ... and {len(written) - 12} more")
    return 0
