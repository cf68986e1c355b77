"""The threaded step (force loop, drift, sphere placement): the serial result bit for bit."""
import numpy as np

from kgsim import Scene, make_template, paper_materials, sphere_template
from kgsim.geometry import box_planes, box_mesh


def _scene(threads):
    sc = Scene(paper_materials(), threads=threads)
    for p in box_planes((-0.03, -0.03, 0.0), (0.03, 0.03, 0.2)):
        sc.add_wall(p)
    sc.add_wall(box_mesh((-0.029, -0.029, 0.0), (0.029, 0.029, 0.2)))
    g = (np.arange(3) - 1.0) * 0.0093
    P = np.array([(x, y, 0.00449 + 0.0093 * k) for x in g for y in g for k in range(3)])
    rng = np.random.default_rng(1)
    sc.add_bodies(sphere_template(0.0045), P, velocities=rng.uniform(-0.3, 0.3, P.shape))
    pair = make_template({"name": "pair", "solid": {"type": "spheres"},
                          "spheres": [[-0.003, 0, 0, 0.004], [0.003, 0, 0, 0.004]]})
    sc.add_body(pair, (0.0, 0.0, 0.04), velocity=(0, 0, -1.0), omega=(0, 3.0, 5.0))
    return sc


def test_two_threads_match_serial_and_repeat_exactly():
    a, b, c = _scene(1), _scene(2), _scene(2)
    used, walls = [], []
    a.run_steps(200, lambda s: (used.append(s.n_contacts()),
                                walls.append(np.count_nonzero(s.a["wl_h"][:, :3]) + np.count_nonzero(s.a["sp_h"][:, :, :3]))), 20)
    for s in (b, c):
        s.run_steps(200)
    assert max(used) > 3 and max(walls) > 0      # pair and wall contacts were exercised
    for k in ("b_pos", "b_vel", "b_q", "b_L"):
        assert np.array_equal(b.a[k], c.a[k]), k        # deterministic with 2 threads
    # the serial result exactly: the contacts are summed into the bodies in the serial order
    for k in ("b_pos", "b_vel", "b_q", "b_L", "b_omega", "nl_h", "wl_h", "sp_h"):
        assert np.array_equal(a.a[k], b.a[k]), k
