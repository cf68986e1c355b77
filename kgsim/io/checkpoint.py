"""Checkpoint and restart: the whole state (bodies, spheres, walls, neighbour lists with the
contact history, step counter, time-step and effect parameters) in one npz; a restarted run
continues bit for bit."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kgvision.errors import UserError

FORMAT = "kgsim-checkpoint-1"


def save(scene, path) -> None:
    path = Path(path)
    # cbuf is the threaded force loop's scratch (a row per contact candidate), rebuilt on use
    arrays = {f"a_{k}": v for k, v in scene.a.items() if k != "cbuf"}
    meta = json.dumps({"format": FORMAT, **scene.meta()})
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, meta=np.array(meta), **arrays)
    tmp.replace(path)


def read(path) -> tuple[dict, dict]:
    """``(meta, arrays)`` of a checkpoint file (``Scene.load_checkpoint`` builds the scene from
    them: this module knows the file, not the scene, so the two do not import each other)."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
        meta = json.loads(str(z["meta"]))
    except (OSError, KeyError, ValueError) as exc:
        raise UserError(f"{path}: not a kgsim checkpoint ({exc})") from None
    if meta.get("format") != FORMAT:
        raise UserError(f"{path}: checkpoint format '{meta.get('format')}', expected '{FORMAT}'")
    return meta, {k[2:]: z[k].copy() for k in z.files if k.startswith("a_")}
