"""Legacy ASCII VTK polydata (readable by ParaView; format: "The VTK User's Guide", file formats).

Spheres: one point per sphere with point data radius, velocity (of the sphere centre), clump_id
(body index) and template id; ParaView's Glyph filter (sphere, scale by radius) draws them.
Walls: triangles, with the wall index as cell data.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from kgsim.geometry import Mesh, Plane, Plate, wall_triangles


def _f(a) -> str:
    return "\n".join(" ".join(f"{x:.9g}" for x in row) for row in np.atleast_2d(a)) + "\n"


def write_spheres_vtk(path, pos, radius, velocity, body, template) -> None:
    n = len(pos)
    with open(path, "w") as fh:
        fh.write("# vtk DataFile Version 3.0\nkgsim spheres\nASCII\nDATASET POLYDATA\n")
        fh.write(f"POINTS {n} double\n")
        if n:
            fh.write(_f(pos))
        fh.write(f"VERTICES {n} {2 * n}\n")
        fh.write("".join(f"1 {i}\n" for i in range(n)))
        fh.write(f"POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default\n")
        fh.write("".join(f"{r:.9g}\n" for r in radius))
        fh.write("VECTORS velocity double\n")
        if n:
            fh.write(_f(velocity))
        fh.write("SCALARS clump_id int 1\nLOOKUP_TABLE default\n" + "".join(f"{int(b)}\n" for b in body))
        fh.write("SCALARS template_id int 1\nLOOKUP_TABLE default\n" + "".join(f"{int(t)}\n" for t in template))


def write_walls_vtk(path, verts_list, tris_list) -> None:
    V, T, W = [], [], []
    off = 0
    for w, (v, t) in enumerate(zip(verts_list, tris_list)):
        V.append(v)
        T.append(t + off)
        W += [w] * len(t)
        off += len(v)
    V = np.vstack(V) if V else np.zeros((0, 3))
    T = np.vstack(T) if T else np.zeros((0, 3), int)
    with open(path, "w") as fh:
        fh.write("# vtk DataFile Version 3.0\nkgsim walls\nASCII\nDATASET POLYDATA\n")
        fh.write(f"POINTS {len(V)} double\n")
        if len(V):
            fh.write(_f(V))
        fh.write(f"POLYGONS {len(T)} {4 * len(T)}\n")
        fh.write("".join(f"3 {a} {b} {c}\n" for a, b, c in T))
        fh.write(f"CELL_DATA {len(T)}\nSCALARS wall_id int 1\nLOOKUP_TABLE default\n" + "".join(f"{w}\n" for w in W))


def current_wall_triangles(scene):
    """Wall triangles at the scene's current time (moved by their motions)."""
    from kgsim.engine.kernels import wall_motion, _move_point
    out_v, out_t = [], []
    t = scene.time
    for w, wall in enumerate(scene.walls):
        v, tri = wall_triangles(wall)
        th, dx, dy, dz, _ = wall_motion(scene.a["w_kin"], w, t)
        mv = np.array([_move_point(scene.a["w_kin"], w, th, dx, dy, dz, *p) for p in v])
        out_v.append(mv)
        out_t.append(np.asarray(tri))
    return out_v, out_t


def write_scene_vtk(scene, path, walls_path=None) -> None:
    """Write spheres to ``path`` and walls to ``walls_path`` (default: <path stem>_walls.vtk)."""
    path = Path(path)
    a = scene.a
    write_spheres_vtk(path, a["s_pos"], a["s_rad"], a["s_vel"], a["s_body"], a["b_template"][a["s_body"]])
    if scene.walls:
        wp = Path(walls_path) if walls_path else path.with_name(path.stem + "_walls.vtk")
        write_walls_vtk(wp, *current_wall_triangles(scene))
