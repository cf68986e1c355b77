"""What a virtual trial's result depends on beyond its run spec, for the run keys.

A stored run is reused whenever its key matches, so the key must change with everything
that changes the result: the run spec (test, conditions, parameters, seed, options), the
simulator's version and effects (``spec.run_key``) and, for the DEM, the engine's source
(``kgsim.experiments._engine.engine_version``: a hash of every kgsim source and data file),
the resolved bench configuration of the trial (``kgsim.experiments.config_for``: the stalk
template, the time step fraction, the Verlet skin, the sizes), the templates' geometry and
the code that turns the simulated trial into the lab's record (all of ``kgvision``,
``pipelines.campaign.dem``, ``pipelines.campaign.observables``, ``stacking.pile_row``). A hand-kept version
string misses the edits nobody bumps it for, and a stale store or scene cache then gives
another answer than a fresh machine (the cause of two ``kg demo`` runs of one commit
disagreeing).
"""
from __future__ import annotations

import dataclasses
import hashlib
from functools import lru_cache
from pathlib import Path


def files_digest(root: Path, pattern: str = "*.py") -> str:
    """sha256 over the relative paths and bytes of ``root``'s files matching ``pattern``
    (recursively, sorted; caches left out)."""
    h = hashlib.sha256()
    root = Path(root)
    files = [root] if root.is_file() else sorted(root.rglob(pattern))
    for f in files:
        if not f.is_file() or "__pycache__" in f.parts:
            continue
        h.update(f.name.encode() if root.is_file() else f.relative_to(root).as_posix().encode())
        h.update(b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _function_sources(path: Path, names: tuple[str, ...]) -> list[str]:
    """The source text of top-level functions of a module file, read without importing it
    (``dem`` and ``stacking`` import this module: importing them here would make a circle)."""
    import ast
    text = path.read_text()
    found = {n.name: ast.get_source_segment(text, n) for n in ast.parse(text).body
             if isinstance(n, ast.FunctionDef)}
    return [found[n] for n in names]


@lru_cache(maxsize=1)
def measurement_fingerprint() -> str:
    """Hash of the code that makes a simulated trial into the record the campaign stores."""
    import kgvision
    kv = Path(kgvision.__file__).resolve().parent
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    # the whole of kgvision: its measuring code calls helpers across the package
    for part in (files_digest(kv), files_digest(here / "dem.py"),
                 files_digest(here / "observables.py"),
                 *_function_sources(here / "stacking.py", ("pile_row", "height_ratio"))):
        h.update(part.encode() + b"\0")
    return h.hexdigest()[:16]


def _templates(test: str, cfg) -> list[str]:
    names = [m[0] for m in getattr(cfg, "mix", ())]
    for k in ("template", "row_template"):
        if isinstance(getattr(cfg, k, None), str):
            names.append(getattr(cfg, k))
    return sorted(set(names))


def dem_context(test: str, conditions: dict, params: dict, quick: bool) -> dict:
    """The part of a DEM run's key that its spec does not hold (see the module docstring)."""
    from kgsim.experiments import Params, config_for
    from kgsim.experiments._engine import engine_version, templates_signature
    cfg = config_for(test, conditions, quick, Params.from_dict(dict(params), source="run spec"))
    return {"engine": engine_version(), "config": dataclasses.asdict(cfg),
            "templates": templates_signature(_templates(test, cfg)),
            "measurement": measurement_fingerprint()}


@lru_cache(maxsize=1)
def vision_fingerprint() -> str:
    """Hash of kgvision's source: a measurement of a lab folder is reused only by the same
    measuring code (``kg calibrate`` keeps ``OUT/measurements.csv`` under this key too)."""
    import kgvision
    return files_digest(Path(kgvision.__file__).resolve().parent)[:16]
