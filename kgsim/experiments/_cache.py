"""A small on-disk cache of prepared scenes (e.g. a filled funnel before release).

Filling the funnel costs a large share of a stacking run and is the same for every run of a
design with one shape mix and seed, so it is done once and stored under a key that hashes
everything the filled state depends on (geometry, shape mix, count, seed, the filling's own
contact parameters, the engine version). Entries are ``.npz`` files of named arrays; a corrupt or
partial entry is ignored and rebuilt.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def default_dir() -> Path:
    """``$KGSIM_CACHE`` or ``~/.cache/kgcal/scenes``."""
    env = os.environ.get("KGSIM_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "kgcal" / "scenes"


def key_of(obj) -> str:
    """Stable hash of a JSON-able description (sorted keys, floats via repr)."""
    text = json.dumps(obj, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def load(name: str, key: str, cache_dir=None) -> dict | None:
    path = Path(cache_dir or default_dir()) / f"{name}-{key}.npz"
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception:       # a partial write from an interrupted run: rebuild it
        return None


def store(name: str, key: str, arrays: dict, cache_dir=None) -> Path:
    """Write atomically (temporary file, then rename), so a reader never sees half a file."""
    d = Path(cache_dir or default_dir())
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{name}-{key}.npz"
    fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path
