"""Export a calibration to LIGGGHTS, Yade and EDEM, and import a set from them.

    from pipelines.export import export, import_set
    export("out/calibration.json", "liggghts", "out/liggghts")
    import_set("lab/materials.in", "out/imported/calibration.json")

See docs/export.md for what each file holds and how the models of the codes compare.
"""
from __future__ import annotations

from .calset import CalibratedSet, Estimate, read_calibration, write_calibration

__all__ = ["CalibratedSet", "Estimate", "read_calibration", "write_calibration",
           "TARGETS", "export", "import_set"]

TARGETS = ("liggghts", "yade", "edem")


def export(calibration, target: str, out_dir):
    """Write ``calibration`` (a calibration.json path or a ``CalibratedSet``) for ``target``
    into ``out_dir``; returns the list of paths written."""
    from kgvision.errors import UserError
    from pathlib import Path
    cs = calibration if isinstance(calibration, CalibratedSet) else read_calibration(calibration)
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise UserError(f"{out_dir}: exists and is not a folder; give -o a folder to write into")
    if target == "liggghts":
        from .liggghts import export_liggghts
        return export_liggghts(cs, out_dir)
    if target == "yade":
        from .yade import export_yade
        return export_yade(cs, out_dir)
    if target == "edem":
        from .edem import export_edem
        return export_edem(cs, out_dir)
    raise UserError(f"export target {target!r} unknown; expected one of {', '.join(TARGETS)}")


FORMATS = ("liggghts", "edem")


def import_set(source, out_dir, fmt: str | None = None, stalk_type: int = 1,
               steel_type: int = 2, rolling: str | None = None):
    """Read a LIGGGHTS material block or an EDEM-style interaction table and write
    ``out_dir/calibration.json``. ``fmt`` None: ``.csv`` is EDEM, anything else LIGGGHTS.
    Returns ``(path written, CalibratedSet, warnings)``."""
    from pathlib import Path

    from kgvision.errors import UserError
    src = Path(source)
    fmt = fmt or ("edem" if src.suffix.lower() == ".csv" else "liggghts")
    if fmt == "liggghts":
        from .liggghts import import_liggghts
        cs, warns = import_liggghts(src, stalk_type=stalk_type, steel_type=steel_type)
    elif fmt == "edem":
        from .edem import import_edem
        cs, warns = import_edem(src, rolling=rolling)
    else:
        raise UserError(f"import format {fmt!r} unknown; expected one of {', '.join(FORMATS)}")
    import hashlib
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise UserError(f"{out_dir}: exists and is not a folder; give -o a folder to write into")
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    path = write_calibration(cs, Path(out_dir) / "calibration.json",
                             imported_from=f"{src.name} sha256 {sha}", fmt=fmt, warnings=warns)
    return path, cs, warns
