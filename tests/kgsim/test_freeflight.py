"""Free-flight stepping (kgsim.freeflight, Scene.run_sampled): the same numbers as the engine."""
import math

import numpy as np

from kgsim import Scene, paper_materials, sphere_template
from kgsim.experiments.bounce import BounceConfig, run_bounce
from kgsim.experiments.throw import LaunchState, fly


def test_drop_with_free_flight_gives_the_exact_steppings_record():
    # a stalk dropped 100 mm on steel in a random orientation: it lands on one end and spins
    # off, so the flight after the rebound exercises the free rotation too
    cfg = dict(H0_mm=100.0, surface="steel", orientation="random", after_contact_s=0.12)
    exact = run_bounce(BounceConfig(free_flight=False, **cfg), seed=3)
    free = run_bounce(BounceConfig(free_flight=True, **cfg), seed=3)
    assert exact and free
    eng = free.provenance["engine"]
    assert eng["steps"] == exact.provenance["engine"]["steps"]
    assert eng["free_flight_steps"] > 0.9 * eng["steps"]       # the fall and the rebound fly
    assert exact.provenance["engine"]["free_flight_steps"] == 0
    assert abs(exact.H0_mm - 100.0) < 3.0 and 0.2 < exact.e < 0.9
    for k in ("H0_mm", "H1_mm", "e", "t_contact_s", "t_apex_s"):
        assert math.isclose(getattr(free, k), getattr(exact, k), rel_tol=1e-12, abs_tol=1e-15), k
    for k in ("t_s", "height_mm", "orientation_deg"):
        np.testing.assert_allclose(getattr(free, k), getattr(exact, k), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(free.provenance["x_mm"], exact.provenance["x_mm"], rtol=0,
                               atol=1e-12)
    spin = np.ptp(np.unwrap(np.radians(exact.orientation_deg)))
    assert spin > 0.1                       # the stalk did turn after its contact


def test_free_fall_of_a_sphere_is_velocity_verlet_with_constant_g():
    sc = Scene(paper_materials())
    sc.add_body(sphere_template(0.005), position=(0.0, 0.0, 1.0), velocity=(0.3, 0.0, 0.0))
    dt = sc.dt
    steps = np.arange(1000, 40001, 1000)
    P, Q = sc.run_sampled(steps, [0])
    assert sc.n_free_steps == 40000 - 1     # the first step runs in the engine (set-up)
    t = steps * dt
    # velocity Verlet integrates a constant acceleration exactly: z = z0 - g t^2 / 2
    np.testing.assert_allclose(P[:, 0, 2], 1.0 - 0.5 * 9.81 * t ** 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P[:, 0, 0], 0.3 * t, rtol=1e-12)
    np.testing.assert_array_equal(Q[:, 0], np.tile([1.0, 0, 0, 0], (len(steps), 1)))


def test_no_free_flight_near_a_wall_or_with_another_body_force():
    from kgsim.geometry import Plane
    sc = Scene(paper_materials())
    sc.add_wall(Plane((0, 0, 0), (0, 0, 1), "steel"))
    sc.add_body(sphere_template(0.005), position=(0.0, 0.0, 0.0052))    # 0.2 mm above
    sc.run_steps(1)
    assert sc.free_flight_steps(1000) == 0
    sc2 = Scene(paper_materials())
    sc2.add_wall(Plane((0, 0, 0), (0, 0, 1), "steel"))
    sc2.add_body(sphere_template(0.005), position=(0.0, 0.0, 1.005))    # 1 m above
    sc2.run_steps(1)
    n = sc2.free_flight_steps(10 ** 6)
    # the clearance less half the skin (2.5 mm / 2), fallen from (nearly) rest
    T = math.sqrt(2 * (1.0 - 0.00125) / 9.81)
    assert 0.999 * T < (n + 1) * sc2.dt <= T + sc2.dt
    assert sc2.free_flight_steps(1000) == 1000
    sc2.set_effect("quadratic_drag")
    assert sc2.free_flight_steps(1000) == 0


def test_flight_replay_is_the_same_with_and_without_free_flight():
    L = [LaunchState(vel_mps=(4.0, 1.0, 0.0), spin_rad_s=(0.0, 0.0, 30.0)),
         LaunchState(vel_mps=(5.0, 0.5, 0.0), spin_rad_s=(5.0, 1.0, 20.0),
                     quat=(0.9, 0.1, 0.3, 0.2))]
    a = fly(L, free_flight=False)
    b = fly(L, free_flight=True)
    assert b.provenance["engine"]["free_flight_steps"] > 0.99 * b.provenance["engine"]["steps"]
    assert a.distance_mm == b.distance_mm and 500 < a.distance_mm < 1500
    np.testing.assert_array_equal(a.x_mm, b.x_mm)
    np.testing.assert_array_equal(a.y_mm, b.y_mm)


def test_stalk_row_as_one_body_with_free_flight_gives_the_same_record():
    cfg = dict(H0_mm=60.0, surface="stalk", orientation="level", after_contact_s=0.08)
    exact = run_bounce(BounceConfig(free_flight=False, row_body="per_stalk", **cfg), seed=1)
    fast = run_bounce(BounceConfig(**cfg), seed=1)
    assert exact and fast
    assert exact.provenance["engine"]["n_bodies"] == 10 and fast.provenance["engine"]["n_bodies"] == 2
    assert abs(exact.H0_mm - 60.0) < 3.0 and 0.1 < exact.e < 0.9
    for k in ("H0_mm", "H1_mm", "e", "t_contact_s", "t_apex_s"):
        assert math.isclose(getattr(fast, k), getattr(exact, k), rel_tol=1e-12, abs_tol=1e-15), k
    for k in ("t_s", "height_mm", "orientation_deg"):
        np.testing.assert_allclose(getattr(fast, k), getattr(exact, k), rtol=1e-12, atol=1e-12)
