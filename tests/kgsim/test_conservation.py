"""Energy of an elastic frictionless pack; free rotation of an asymmetric clump."""
import numpy as np

from kgsim import Scene, make_template, sphere_template, paper_templates
from kgsim.engine.kernels import qrot, qrot_inv
from kgsim.geometry import box_planes
from kgsim.validation import one_pair_materials


def test_elastic_pack_energy_100k_steps():
    sc = Scene(one_pair_materials(1.0, 0.0, 0.0, rolling="none"), dt_fraction=0.1)
    for p in box_planes((-0.02, -0.02, 0.0), (0.02, 0.02, 0.06), open_top=False):
        sc.add_wall(p)
    rng = np.random.default_rng(3)
    pos = [(x, y, z) for x in (-0.01, 0.01) for y in (-0.01, 0.01) for z in (0.01, 0.03)]
    sc.add_bodies(sphere_template(0.0045), pos, velocities=rng.uniform(-0.5, 0.5, (len(pos), 3)))
    sc.add_body(sphere_template(0.004), (0.0, 0.0, 0.05), velocity=(0.3, -0.2, 0.0))
    E0 = sc.total_energy()
    rec = []
    sc.run_steps(100_000, lambda s: rec.append(s.total_energy()), 500)
    dev = np.max(np.abs(np.array(rec) / E0 - 1))
    assert dev < 0.005, dev
    assert sc.n_rebuilds > 5      # the pack moved: lists were rebuilt, contacts happened


def test_torque_free_clump_conserves_L_and_KE():
    T = paper_templates()
    sc = Scene(one_pair_materials(0.5), dt=1e-5, gravity=(0.0, 0.0, 0.0))
    w0 = np.array([3.0, 25.0, -7.0])
    q0 = np.array([0.9, 0.1, -0.3, 0.2])
    b = sc.add_body(T["semi"], (0, 0, 0), orientation=q0, omega=w0)
    I = sc.a["b_inertia"][b]
    assert len(set(np.round(I / I.max(), 6))) == 3          # an asymmetric top

    def L_of(s):
        q, w = s.orientations[b], s.angular_velocities[b]
        return np.array(qrot(*q, *(np.array(qrot_inv(*q, *w)) * I)))
    L0 = L_of(sc)
    K0 = 0.5 * L0 @ w0
    ws = []
    sc.run_steps(10_000, lambda s: ws.append(s.angular_velocities[b].copy()), 1000)
    L1 = L_of(sc)
    K1 = 0.5 * L1 @ sc.angular_velocities[b]
    assert np.linalg.norm(L1 - L0) < 1e-6 * np.linalg.norm(L0)
    assert abs(K1 / K0 - 1) < 1e-6
    # it really tumbled: the world angular velocity changed direction
    assert np.linalg.norm(ws[-1] / np.linalg.norm(ws[-1]) - w0 / np.linalg.norm(w0)) > 0.05
