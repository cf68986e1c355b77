"""Hand a ``kgsim.Scene`` that the fast path can run over to a ``SphereBox``.

The fast path covers scenes whose bodies are all free single spheres of one material, whose
walls are all static infinite planes of one material, with CDT (or no) rolling friction, the
EDEM damping map and no effect other than gravity.  ``fastpath_reason(scene)`` says why a scene
does not qualify (None when it does); ``sphere_box_from_scene(scene)`` builds the SphereBox from
the scene's current state.
"""
from __future__ import annotations

import numpy as np

from kgvision.errors import UserError

from .sphere_box import Interaction, SphereBox


def fastpath_reason(scene) -> str | None:
    """None if ``scene`` can run on the fast path, else the first reason it cannot."""
    from kgsim.geometry import STATIC, Plane

    ms = scene.materials
    if getattr(ms, "rolling", "cdt") not in ("cdt", "none"):
        return f"rolling model '{ms.rolling}' (the fast path has CDT only)"
    if getattr(ms, "damping_map", "edem") != "edem":
        return f"damping map '{ms.damping_map}' (the fast path has the EDEM map only)"
    extra = sorted(set(scene.effects) - {"gravity"})
    if extra:
        return f"effects {extra} (the fast path has gravity only)"
    if len(scene.a["b_mass"]) == 0:
        return "no bodies"
    if np.any(scene.a["b_flags"] & 1):
        return "fixed bodies"
    mats = set()
    for t in scene.templates:
        if len(t.radii) != 1 or np.abs(np.asarray(t.centers)).max() > 1e-12 * t.radii[0]:
            return f"template '{t.name}' is not a single centred sphere"
        mats.add(t.material)
    if len(mats) != 1:
        return f"particles of several materials {sorted(mats)}"
    wmats = set()
    for w in scene.walls:
        if not isinstance(w, Plane):
            return f"wall '{getattr(w, 'name', w)}' is not an infinite plane"
        if w.motion is not None and w.motion != STATIC:
            return f"wall '{w.name}' moves"
        wmats.add(w.material)
    if len(wmats) > 1:
        return f"walls of several materials {sorted(wmats)}"
    return None


def sphere_box_from_scene(scene, threads: int | None = None) -> SphereBox:
    """A SphereBox with the scene's state, materials, planes, gravity, time step and skin."""
    from kgsim.geometry import Plane

    why = fastpath_reason(scene)
    if why is not None:
        raise UserError(f"this scene cannot run on the sphere fast path: {why}")
    ms = scene.materials
    pmat = scene.templates[0].material
    part = ms.materials[pmat]
    wmat = scene.walls[0].material if scene.walls else pmat
    wall = ms.materials[wmat]
    roll = getattr(ms, "rolling", "cdt") == "cdt"

    def inter(a, b):
        i = ms.pair(a, b)
        return Interaction(i.restitution, i.friction, i.rolling_friction if roll else 0.0)

    radii = np.array([scene.templates[t].radii[0] for t in scene.a["b_template"]])
    g = scene.effects.get("gravity", [0.0, 0.0, 0.0])
    dt = scene.dt_user if scene.dt_user is not None else scene.dt_fraction * scene.rayleigh_time()
    skin = scene.skin_user if scene.skin_user is not None else 0.5 * radii.min()
    planes = [Plane(tuple(w.point), tuple(w.normal)) for w in scene.walls]
    return SphereBox(scene.positions, scene.velocities, radii, part, wall, inter(pmat, pmat),
                     inter(pmat, wmat), planes, dt=dt, gravity=tuple(g[:3]), skin=skin,
                     threads=threads, angular_velocities=scene.angular_velocities)
