"""``kg import FILE -o DIR``: a LIGGGHTS material block or an EDEM-style interaction table
into ``DIR/calibration.json``, for ``kg compare`` and ``kg diagnose`` (pipelines.export)."""
from __future__ import annotations

HELP = "read a LIGGGHTS material block or an EDEM interaction table into calibration.json"
EXAMPLE = """\
kg import lab/materials.in -o out/lab_set                  # LIGGGHTS fix property/global block
kg import lab/interactions.csv -o out/lab_set              # EDEM-style CR, CSF, CRF table
kg compare LAB --params out/lab_set/calibration.json -o out/cmp"""


def add_arguments(p) -> None:
    p.add_argument("source", help="a LIGGGHTS input with fix property/global lines, or a CSV")
    p.add_argument("-o", "--out", required=True, help="folder for calibration.json")
    p.add_argument("--format", choices=("liggghts", "edem"), default=None,
                   help="default: .csv is edem, anything else liggghts")
    p.add_argument("--stalk-type", type=int, default=1, help="LIGGGHTS atom type of the stalk")
    p.add_argument("--steel-type", type=int, default=2, help="LIGGGHTS atom type of the steel")
    p.add_argument("--rolling", choices=("cdt", "epsd", "none"), default=None,
                   help="EDEM table: the rolling-friction model if the table does not name it")


def run(args) -> int:
    from pipelines.export import import_set
    path, cs, warns = import_set(args.source, args.out, fmt=args.format,
                                 stalk_type=args.stalk_type, steel_type=args.steel_type,
                                 rolling=args.rolling)
    for n, v in cs.values().items():
        u = cs.parameters[n].uncertainty
        print(f"  {n:<16} {v:.6g}" + (f" +- {u:.3g}" if u is not None else ""))
    print(f"  rolling friction: {cs.rolling_model}")
    for w in warns:
        print(f"note: {w}")
    print(f"wrote {path}")
    return 0
