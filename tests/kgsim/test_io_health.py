"""VTK output, checkpoint/restart bit for bit, health checks, time-step guard."""
import math
import warnings

import numpy as np
import pytest

from kgvision.errors import UserError
from kgsim import Scene, SimulationError, paper_materials, paper_templates, sphere_template
from kgsim.geometry import Plane, Plate, Motion, funnel
from kgsim.validation import one_pair_materials


def _pack(mat=None):
    sc = Scene(mat or paper_materials())
    sc.add_wall(Plane((0, 0, 0), (0, 0, 1), "steel"))
    sc.add_wall(Plate((0.0, 0.0, 0.0), (0.04, 0, 0), (0, 0, 0.03), "steel", Motion.rotation((0, 0, 0), (0, 0, 1), 30)))
    sc.add_wall(funnel(0.09, 0.015, 0.05, 0.03))
    T = paper_templates()
    rng = np.random.default_rng(5)
    pos = [(x, y, 0.02 + 0.03 * k) for k in range(2) for x in (-0.03, 0.03) for y in (-0.03, 0.03)]
    tl = [T[n] for n in ("small", "medium", "large", "semi")] * 2
    sc.add_bodies(tl, pos, rng.normal(size=(8, 4)), rng.uniform(-0.3, 0.3, (8, 3)) + [0, 0, -0.6])
    sc.add_body(sphere_template(0.0045), (0.012, 0.0, 0.1), velocity=(0, 0, -1.0))
    return sc


def _parse_legacy_vtk(path):
    lines = open(path).read().split("\n")
    assert lines[0].startswith("# vtk DataFile Version") and lines[2] == "ASCII" and lines[3] == "DATASET POLYDATA"
    out = {}
    i = 4
    while i < len(lines):
        tok = lines[i].split()
        if not tok:
            i += 1
            continue
        if tok[0] == "POINTS":
            n = int(tok[1])
            out["points"] = np.array([list(map(float, l.split())) for l in lines[i + 1:i + 1 + n]]).reshape(n, 3)
            i += 1 + n
        elif tok[0] in ("VERTICES", "POLYGONS"):
            n = int(tok[1])
            cells = [list(map(int, l.split())) for l in lines[i + 1:i + 1 + n]]
            assert sum(len(c) for c in cells) == int(tok[2]) and all(c[0] == len(c) - 1 for c in cells)
            out[tok[0]] = cells
            i += 1 + n
        elif tok[0] in ("POINT_DATA", "CELL_DATA"):
            out["n_" + tok[0]] = int(tok[1])
            i += 1
        elif tok[0] == "SCALARS":
            n = out.get("n_POINT_DATA") if "POLYGONS" not in out else out["n_CELL_DATA"]
            out[tok[1]] = np.array([float(l) for l in lines[i + 2:i + 2 + n]])
            i += 2 + n
        elif tok[0] == "VECTORS":
            n = out["n_POINT_DATA"]
            out[tok[1]] = np.array([list(map(float, l.split())) for l in lines[i + 1:i + 1 + n]])
            i += 1 + n
        else:
            raise AssertionError(f"unexpected line {lines[i]!r}")
    return out


def test_vtk_files_are_valid(tmp_path):
    sc = _pack()
    sc.run_steps(300)
    sc.write_vtk(tmp_path / "s.vtk")
    d = _parse_legacy_vtk(tmp_path / "s.vtk")
    assert d["points"].shape == (sc.n_spheres, 3)
    assert np.allclose(d["points"], sc.sphere_positions, rtol=1e-8, atol=1e-12)
    assert np.allclose(d["radius"], sc.sphere_radii)
    assert np.array_equal(d["clump_id"], sc.sphere_body)
    assert d["velocity"].shape == (sc.n_spheres, 3) and len(d["VERTICES"]) == sc.n_spheres
    w = _parse_legacy_vtk(tmp_path / "s_walls.vtk")
    assert len(w["POLYGONS"]) == 2 + 2 + 64 and set(w["wall_id"]) == {0, 1, 2}
    assert max(max(c[1:]) for c in w["POLYGONS"]) < len(w["points"])


def test_checkpoint_restart_is_bit_for_bit(tmp_path):
    a = _pack()
    used = []
    a.run_steps(3000, lambda s: used.append(np.count_nonzero(s.a["sp_h"][:, :, :3]) + np.count_nonzero(s.a["nl_h"][:, :3])), 50)
    b = _pack()
    b.run_steps(1700)
    b.save_checkpoint(tmp_path / "c.npz")
    c = Scene.load_checkpoint(tmp_path / "c.npz")
    c.run_steps(1300)
    assert c.step == a.step == 3000
    assert sum(used) > 0     # tangential history was in use during the run
    for k in a.a:
        assert np.array_equal(a.a[k], c.a[k]), k


def test_health_check_names_step_and_body():
    sc = Scene(one_pair_materials(0.5), gravity=(0, 0, 0), vmax=20.0)
    sc.add_body(sphere_template(0.0045), (0, 0, 0))
    sc.add_body(sphere_template(0.0045), (0.1, 0, 0), velocity=(30.0, 0, 0))
    with pytest.raises(SimulationError) as ei:
        sc.run_steps(10)
    msg = str(ei.value)
    assert "step 1" in msg and "body 1" in msg and "speed" in msg and ei.value.body == 1
    sc = Scene(one_pair_materials(0.5), gravity=(0, 0, 0))
    sc.add_body(sphere_template(0.0045), (0, 0, 0))
    sc.add_body(sphere_template(0.0045), (0.0, 0, 0.004))
    with pytest.raises(SimulationError, match=r"step 0 .*body 0 .*overlap"):   # found before the first step
        sc.run_steps(5)
    sc = Scene(one_pair_materials(0.5), gravity=(0, 0, 0))
    sc.add_body(sphere_template(0.0045), (0, 0, 0))
    sc.a["b_L"][0, 1] = np.nan
    with pytest.raises(SimulationError, match=r"step 1 .*body 0 .*non-finite"):
        sc.run_steps(5)


def test_energy_limit_names_the_most_energetic_body():
    sc = Scene(one_pair_materials(0.5), gravity=(0, 0, 0), ke_limit=1e-3)
    sc.add_body(sphere_template(0.0045), (0, 0, 0), velocity=(0.1, 0, 0))
    sc.add_body(sphere_template(0.0045), (0.1, 0, 0), velocity=(3.0, 0, 0))   # 0.5 m v^2 = 1.9e-3 J
    with pytest.raises(SimulationError, match=r"step 1 .*body 1 .*kinetic energy"):
        sc.run_steps(3)


def test_time_step_guard():
    tpl = sphere_template(0.0045)
    sc = Scene(paper_materials())
    sc.add_body(tpl, (0, 0, 0.1))
    tr = sc.rayleigh_time()
    # T_R = pi R sqrt(rho/G)/(0.1631 nu + 0.8766) = 1.55e-4 s for the benchmark sphere (README)
    assert tr == pytest.approx(math.pi * 0.0045 * math.sqrt(1090 / 10.45e6) / (0.1631 * 0.34 + 0.8766))
    assert tr == pytest.approx(1.55e-4, rel=0.01)
    assert sc.dt == pytest.approx(0.15 * tr)
    sc = Scene(paper_materials(), dt=0.5 * tr)
    sc.add_body(tpl, (0, 0, 0.1))
    with pytest.raises(UserError, match="Rayleigh"):
        sc.run_steps(1)
    sc = Scene(paper_materials(), dt=0.3 * tr)
    sc.add_body(tpl, (0, 0, 0.1))
    with pytest.warns(UserWarning, match="Rayleigh"):
        sc.run_steps(1)


def test_mid_run_insertion_keeps_dt_and_checks_it():
    sc = Scene(paper_materials())
    sc.add_body(sphere_template(0.0045), (0, 0, 0.05))
    sc.run(0.01)
    dt = sc.dt
    sc.add_body(sphere_template(0.004), (0.02, 0, 0.05))     # 0.17 T_R of the new sphere: fine
    sc.run(0.02)
    assert sc.dt == dt and sc.step == round(0.02 / dt + 0.4999)
    sc.add_body(sphere_template(0.001), (0.05, 0, 0.05))     # 0.67 T_R: refused
    with pytest.raises(UserError, match="Rayleigh time"):
        sc.run(0.03)
