"""Numba's on-disk cache, in a folder named by the sources of the whole distribution.

numba's ``cache=True`` checks only the source file that defines a function: an edit of a
function it calls in another file is not seen, and the machine code compiled from the old
source is loaded again (numba's documentation, "Notes on Caching": "changes in other files
... are not detected"; numba pull requests #8396 and #9563 would extend it and are not
merged). kgsim's kernels call the contact laws, rotation helpers and effects of other
files, so after an update, or between two checkouts of different commits, a warm cache could
run old physics. To rule that out, unless the user has chosen ``NUMBA_CACHE_DIR`` himself,
the cache goes to ``<user cache>/kgcal/numba/<hash>``, where the hash covers every ``.py``
file of kgvision, kgsim and pipelines: any edit anywhere gives a new folder, so a cache is
only ever read by the sources that wrote it.

This module is imported first by ``kgvision/__init__.py`` (kgsim and pipelines import
kgvision before numba), so the variable is set before numba reads its configuration; where
numba is already imported, its ``config.CACHE_DIR`` is set as well (numba reads it when a
``cache=True`` function is decorated).
"""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

_PACKAGES = ("kgvision", "kgsim", "pipelines")


def sources_hash(root: Path | None = None) -> str:
    """sha1 (16 hex) of the relative paths and bytes of every .py file of the distribution."""
    root = Path(__file__).resolve().parent.parent if root is None else Path(root)
    h = hashlib.sha1()
    for pkg in _PACKAGES:
        base = root / pkg
        if not base.is_dir():
            continue
        for p in sorted(base.rglob("*.py")):
            h.update(p.relative_to(root).as_posix().encode())
            h.update(b"\0")
            h.update(p.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:16]


def _user_cache() -> Path:
    xdg = os.environ.get("XDG_CACHE_HOME")
    return Path(xdg) if xdg else Path.home() / ".cache"


def _prune(current: Path, max_age_days: float = 30.0) -> None:
    """Touch the folder in use; remove sibling folders no checkout has used for a month."""
    import shutil
    import time
    try:
        os.utime(current)
        limit = time.time() - max_age_days * 86400.0
        for other in current.parent.iterdir():
            if other != current and other.is_dir() and other.stat().st_mtime < limit:
                shutil.rmtree(other, ignore_errors=True)
    except OSError:
        pass


def configure() -> str | None:
    """Point numba's cache at the folder of these sources; returns it (None: the user's own)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    d = _user_cache() / "kgcal" / "numba" / sources_hash()
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        # no writable home (a locked-down CI runner): numba falls back to its own locations
        return None
    _prune(d)
    os.environ["NUMBA_CACHE_DIR"] = str(d)
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.config.CACHE_DIR = str(d)
    return str(d)
