"""Moving walls enter the contact law; mesh seams give one contact; effect registry."""
import numpy as np
import pytest

from kgvision.errors import UserError
from kgsim import Scene, sphere_template
from kgsim.effects import EFFECTS
from kgsim.geometry import Mesh, Motion, Plane, box_mesh
from kgsim.validation import one_pair_materials


def test_moving_wall_velocity_enters_contact():
    # a wall moving at u hits a sphere at rest: in the wall frame the sphere arrives at -u and
    # leaves at +e u, so in the lab its speed is (1 + e) u
    e, u = 0.6, 0.5
    sc = Scene(one_pair_materials(e), dt=2e-6, gravity=(0, 0, 0))
    sc.add_wall(Plane((0, 0, -0.0046), (0, 0, 1), "steel", Motion.translation((0, 0, u))))
    b = sc.add_body(sphere_template(0.0045), (0, 0, 0))
    sc.run(0.004)
    assert sc.velocities[b, 2] == pytest.approx((1 + e) * u, rel=0.01)


def test_rotating_plate_throws_tangentially():
    # a frictional sphere lying on a spinning disc-like plate is dragged along the rotation
    sc = Scene(one_pair_materials(0.5, 0.4, 0.0), gravity=(0, 0, -9.81))
    sc.add_wall(Plane((0, 0, 0), (0, 0, 1), "steel", Motion.rotation((0, 0, 0), (0, 0, 1), 60.0)))
    b = sc.add_body(sphere_template(0.0045), (0.05, 0.0, 0.0045))
    sc.run(0.05)
    assert sc.velocities[b, 1] > 0.02        # dragged in +y at x > 0 (counter-clockwise spin)


def test_mesh_seam_gives_one_contact():
    # a sphere resting on the diagonal seam of a box floor carries its weight once
    sc = Scene(one_pair_materials(0.3, 0.3, 0.0))
    sc.add_wall(box_mesh((-0.05, -0.05, 0.0), (0.05, 0.05, 0.05)))
    tpl = sphere_template(0.0045)
    b = sc.add_body(tpl, (0.0, 0.0, 0.0045))
    sc.run(0.05)
    m = sc.masses[b]
    assert sc.forces[b, 2] == pytest.approx(0.0, abs=1e-3 * m * 9.81)     # balanced, not doubled
    assert sc.positions[b, 2] == pytest.approx(0.0045, abs=2e-5)


def test_effect_registry():
    g = EFFECTS["gravity"]
    assert g.kind == "body" and [p.name for p in g.params] == ["gx", "gy", "gz"] and g.tests
    sc = Scene(one_pair_materials(0.5), gravity=None)
    assert "gravity" not in sc.effects
    with pytest.raises(UserError, match="outside"):
        sc.set_effect("gravity", gz=-1000.0)
    with pytest.raises(UserError, match="unknown effect"):
        sc.set_effect("warp")
    sc.set_effect("gravity", gz=-9.81)
    b = sc.add_body(sphere_template(0.0045), (0, 0, 1.0))
    sc.run(0.1)
    assert sc.positions[b, 2] == pytest.approx(1.0 - 0.5 * 9.81 * sc.time ** 2, rel=1e-9)


def test_recorder_keeps_free_fall_history():
    from kgsim import Recorder
    sc = Scene(one_pair_materials(0.5))
    sc.add_body(sphere_template(0.0045), (0, 0, 1.0), velocity=(0.2, 0, 0))
    rec = Recorder("positions", "kinetic_energy")
    sc.run(0.05, rec, every=100)
    t = np.array(rec.times)
    z = rec["positions"][:, 0, 2]
    assert len(t) >= 5 and np.allclose(z, 1.0 - 0.5 * 9.81 * t ** 2, rtol=0, atol=1e-12)
    assert np.allclose(rec["positions"][:, 0, 0], 0.2 * t, atol=1e-12)
    assert rec["kinetic_energy"].shape == t.shape


def test_switched_off_effects_are_not_compiled():
    from kgsim.engine.codegen import _hooks
    from kgsim.effects import Effect, Param
    none = _hooks([])
    body = none[none.index("def _body_effects"):]
    assert "_k" not in body.split("\n", 1)[1].split("\n\n")[0] and "    return\n" in body
    assert "return beta\n" in none and "e1 =" not in none
    src = _hooks([EFFECTS["gravity"]])
    assert "from kgsim.effects.gravity import body_gravity as _k0" in src and "_k0(ep[0], ep[1], ep[2], t, m" in src
    # a restitution effect enters only the restitution hook, with its parameters after gravity's
    fake = Effect("fake", "restitution", EFFECTS["gravity"].kernel, (Param("a", 0.5, (0, 1)),), "test")
    src = _hooks([EFFECTS["gravity"], fake])
    assert "e1 = _k1(ep[3], e1, vn0, delta, Rs, ms, wall)" in src


def test_kinetic_energy_parts():
    sc = Scene(one_pair_materials(0.5), gravity=(0, 0, 0))
    tpl = sphere_template(0.005)
    b = sc.add_body(tpl, (0, 0, 0), velocity=(1.0, 2.0, 0.0), omega=(0.0, 0.0, 30.0))
    m = sc.masses[b]
    I = 0.4 * m * 0.005 ** 2
    assert sc.kinetic_energy(rotation=False) == pytest.approx(0.5 * m * 5.0)
    assert sc.kinetic_energy() == pytest.approx(0.5 * m * 5.0 + 0.5 * I * 900.0)


def test_plane_plate_and_mesh_floor_give_the_same_impact():
    # a face contact with a triangle or a rectangle is the plane contact: same rebound
    out = []
    for wall in (Plane((0, 0, 0), (0, 0, 1), "steel"),
                 Mesh([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]], [[0, 1, 2], [0, 2, 3]], "steel"),
                 box_mesh((-0.1, -0.1, 0.0), (0.1, 0.1, 0.1))):
        sc = Scene(one_pair_materials(0.656, 0.372, 0.144), dt=1e-6, gravity=(0, 0, 0))
        sc.add_wall(wall)
        b = sc.add_body(sphere_template(0.0045), (0.01, 0.02, 0.0046), velocity=(0.3, 0, -1.0), omega=(0, 20.0, 0))
        sc.run_steps(1500)
        out.append(np.concatenate([sc.velocities[b], sc.angular_velocities[b]]))
    assert abs(out[0][2] / 1.0 - 0.656) < 0.01          # it bounced
    for o in out[1:]:
        assert np.allclose(o, out[0], rtol=1e-9, atol=1e-12)


def test_moving_plane_from_beyond_the_skin_reaches_a_resting_sphere():
    # the sphere never moves before the hit, so no neighbour rebuild happens: a plane that
    # starts 15 mm (many skins) away must still be tested every step because it moves
    e, u = 0.6, 0.5
    sc = Scene(one_pair_materials(e), dt=2e-6, gravity=(0, 0, 0))
    sc.add_wall(Plane((0, 0, -0.02), (0, 0, 1), "steel", Motion.translation((0, 0, u))))
    b = sc.add_body(sphere_template(0.0045), (0, 0, 0))
    sc.run(0.036)
    assert sc.velocities[b, 2] == pytest.approx((1 + e) * u, rel=0.01)


def test_checkpoint_without_plane_candidates_continues_bit_for_bit(tmp_path):
    # a checkpoint from before the per-sphere plane candidates tests every plane until the
    # next rebuild; the run must not differ from one that kept its candidates
    from kgsim.geometry import box_planes
    sc = Scene(one_pair_materials(0.5, 0.4, 0.05))
    for p in box_planes((-0.02, -0.02, 0.0), (0.02, 0.02, 0.1), open_top=True):
        sc.add_wall(p)
    rng = np.random.default_rng(3)
    for k in range(12):
        sc.add_body(sphere_template(0.0045), (rng.uniform(-0.012, 0.012), rng.uniform(-0.012, 0.012),
                                              0.006 + 0.01 * k), velocity=rng.normal(0, 0.3, 3))
    sc.run_steps(3000)
    sc.save_checkpoint(tmp_path / "c.npz")
    a, b = Scene.load_checkpoint(tmp_path / "c.npz"), Scene.load_checkpoint(tmp_path / "c.npz")
    del b.a["pl_mask"]
    a.run_steps(3000)
    b.run_steps(3000)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.angular_momenta, b.angular_momenta)
    assert a.n_contacts() > 0 or np.any(a.positions[:, 2] < 0.006)   # the spheres landed
