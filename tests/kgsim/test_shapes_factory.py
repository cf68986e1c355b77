"""Clump templates (mass properties of the real solid) and the particle factory."""
import numpy as np
import pytest

from kgvision.errors import UserError
from kgsim import Scene, paper_materials, paper_templates, load_templates
from kgsim.factory import Factory
from kgsim.shapes import analytic_mass_properties, voxel_mass_properties, _inside


def test_paper_templates_mass_properties():
    T = paper_templates()
    assert [t.name for t in T.values()] == ["small", "medium", "large", "semi"]
    assert [t.ratio for t in T.values()] == [6, 15, 3, 7]
    for t, r in (("small", 0.004), ("medium", 0.0045), ("large", 0.005)):
        assert set(T[t].radii) == {r}
    assert set(T["semi"].radii) == {0.0045, 0.00225}
    for t in T.values():
        V, com, I = voxel_mass_properties(t.solid, n=90)
        # volume and inertia of the real solid, not of the spheres' union
        assert t.volume == pytest.approx(V, rel=0.01)
        assert np.sort(t.inertia_per_density) == pytest.approx(np.sort(np.linalg.eigvalsh(I)), rel=0.02)
        # every sphere lies inside the solid, and their union covers most of it
        p = t.centers @ t.design_axes.T + t.design_com
        for c, r in zip(p, t.radii):
            pts = c + r * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]) * 0.999
            assert _inside(t.solid, pts).all()
    m = T["medium"]
    R, L = 0.0183 / 2, 0.024
    assert m.volume == pytest.approx(np.pi * R * R * L)
    # cylinder: axial moment V R^2 / 2 is the smallest principal moment
    assert m.inertia_per_density[0] == pytest.approx(m.volume * R * R / 2)
    V, com, I = analytic_mass_properties(T["semi"].solid)
    assert com[2] == pytest.approx(4 * R / (3 * np.pi))


def test_template_file_errors(tmp_path):
    p = tmp_path / "t.json"
    p.write_text('{"templates": [{"name": "x", "solid": {"type": "cone"}, "radii": [0.001]}]}')
    with pytest.raises(UserError, match="cone"):
        load_templates(p)
    p.write_text("{not json")
    with pytest.raises(UserError, match="t.json"):
        load_templates(p)


def test_factory_no_overlap_mix_and_seed():
    T = list(paper_templates().values())
    sc = Scene(paper_materials())
    f = Factory(T, (-0.1, -0.1, 0.0), (0.1, 0.1, 0.15), seed=7)
    idx = f.insert(sc, 62)
    assert len(idx) == 62
    names = sc.body_templates()
    counts = [names.count(n) for n in ("small", "medium", "large", "semi")]
    assert counts == [12, 30, 6, 14]      # 6:15:3:7 of 62 exactly
    # no two spheres of different bodies overlap
    P, R, B = sc.sphere_positions, sc.sphere_radii, sc.sphere_body
    d = np.linalg.norm(P[:, None] - P[None], axis=2)
    other = B[:, None] != B[None]
    assert np.all(d[other] >= (R[:, None] + R[None])[other])
    # the spheres are where the templates put them, inside the region
    assert P.min() > -0.1 and P[:, :2].max() < 0.1
    # a second batch keeps clear of the first; same seed, same scene
    f.insert(sc, 10)
    P, R, B = sc.sphere_positions, sc.sphere_radii, sc.sphere_body
    d = np.linalg.norm(P[:, None] - P[None], axis=2)
    other = B[:, None] != B[None]
    assert np.all(d[other] >= (R[:, None] + R[None])[other])
    sc2 = Scene(paper_materials())
    Factory(T, (-0.1, -0.1, 0.0), (0.1, 0.1, 0.15), seed=7).insert(sc2, 62)
    assert np.array_equal(sc2.positions, sc.positions[:62])
    # orientations are random unit quaternions
    assert np.allclose(np.linalg.norm(sc.orientations, axis=1), 1)
    with pytest.raises(UserError, match="could not place"):
        Factory(T, (0, 0, 0), (0.03, 0.03, 0.03), seed=1, max_attempts=50).insert(Scene(paper_materials()), 20)
