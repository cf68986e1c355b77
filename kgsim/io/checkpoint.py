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
    arrays = {f"a_{k}": v for k, v in scene.a.items()}
    meta = json.dumps({"format": FORMAT, **scene.meta()})
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, meta=np.array(meta), **arrays)
    tmp.replace(path)


def load(path):
    from kgsim.materials import MaterialSet
    from kgsim.scene import Scene, wall_from_dict
    from kgsim.shapes import Template
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
        meta = json.loads(str(z["meta"]))
    except (OSError, KeyError, ValueError) as exc:
        raise UserError(f"{path}: not a kgsim checkpoint ({exc})") from None
    if meta.get("format") != FORMAT:
        raise UserError(f"{path}: checkpoint format '{meta.get('format')}', expected '{FORMAT}'")
    s = meta["settings"]
    sc = Scene(MaterialSet.from_dict(meta["materials"]), dt=s["dt"], dt_fraction=s["dt_fraction"], skin=s["skin"],
               overlap_limit=s["overlap_limit"], vmax=s["vmax"], gravity=None, allow_unsafe_dt=s["allow_unsafe_dt"],
               ke_limit=s.get("ke_limit"), threads=s.get("threads", 1))
    sc.effects = {k: list(v) for k, v in meta["effects"].items()}
    sc.templates = [Template(name=t["name"], centers=np.array(t["centers"]).reshape(-1, 3), radii=np.array(t["radii"]),
                             mass_per_density=t["volume"], inertia_per_density=np.array(t["inertia"]),
                             material=t["material"], ratio=t["ratio"], solid=t["solid"]) for t in meta["templates"]]
    sc.walls = [wall_from_dict(w) for w in meta["walls"]]
    sc.a = {k[2:]: z[k].copy() for k in z.files if k.startswith("a_")}
    return sc
