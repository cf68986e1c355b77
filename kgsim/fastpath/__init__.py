"""Fast path of kgsim for scenes of spheres (one material) and static plane walls.

Public API::

    SphereBox(positions, velocities, radii, particle, wall, pp, pw, planes, dt, ...)
        .run(steps) -> wall seconds; .positions, .velocities, .diagnostics(), .kinetic_energy()
    run_pour(n, steps, threads=None, every=5000) -> PourRun     # the LIGGGHTS pour benchmark
    pour_initial_state(n) -> (positions, velocities)
    fastpath_reason(scene) -> None | str; sphere_box_from_scene(scene, threads=None) -> SphereBox

The OpenMP threading layer is selected on import when numba has it (see ``_threads``).
"""
from ._threads import active_layer, select_layer, set_threads
from .pour import (REFERENCE_TABLE, REFERENCE_WALL_S, PourRun, pour_box, pour_initial_state,
                   run_pour, warm_up)
from .from_scene import fastpath_reason, sphere_box_from_scene
from .sphere_box import Diagnostics, Interaction, Material, Plane, SphereBox, box_planes

select_layer()

__all__ = ["SphereBox", "Material", "Interaction", "Plane", "Diagnostics", "box_planes",
           "run_pour", "PourRun", "pour_box", "pour_initial_state", "warm_up",
           "REFERENCE_TABLE", "REFERENCE_WALL_S", "fastpath_reason", "sphere_box_from_scene", "active_layer", "select_layer", "set_threads"]
