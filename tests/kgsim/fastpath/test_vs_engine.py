"""The sphere fast path agrees with kgsim's general engine (kgsim.Scene) on what both can do."""
from __future__ import annotations

import numpy as np
import pytest

from kgsim import Scene, paper_materials, paper_templates, sphere_template
from kgsim.geometry import box_planes as engine_box
from kgsim.fastpath import (SphereBox, box_planes, fastpath_reason, pour_box, pour_initial_state,
                            sphere_box_from_scene)
from kgsim.fastpath.pour import RADIUS, STALK, STALK_STALK, STALK_STEEL, STEEL


def _pair(pos, vel, om, walls, steps):
    sc = Scene(paper_materials(), dt=2e-5, skin=0.5 * RADIUS)
    if walls:
        for p in engine_box((-0.15, -0.15, 0.0), (0.15, 0.15, 1.0)):
            sc.add_wall(p)
    sc.add_bodies(sphere_template(RADIUS), pos, velocities=vel, omegas=om)
    fp = SphereBox(pos, vel, RADIUS, STALK, STEEL, STALK_STALK, STALK_STEEL,
                   box_planes(0.15, 0.15) if walls else [], dt=2e-5, skin=0.5 * RADIUS,
                   threads=1, angular_velocities=om)
    v0 = fp.velocities.copy()
    sc.run_steps(steps)
    fp.run(steps)
    assert np.abs(fp.velocities - v0).max() > 0.05          # the contact happened
    return sc, fp


def test_oblique_spinning_pair_matches_engine():
    sc, fp = _pair([[0, 0, 0.1], [0.0089, 0.002, 0.1]], [[0.5, 0, 0], [-0.5, 0.1, 0]],
                   [[10, 0, 5], [0, -20, 0]], False, 40)
    assert np.abs(sc.velocities - fp.velocities).max() < 1e-12
    assert np.abs(sc.angular_velocities - fp.angular_velocities).max() < 1e-9


def test_oblique_floor_and_side_wall_impacts_match_engine():
    sc, fp = _pair([[0, 0, 0.0046], [0.1455, 0.05, 0.05]], [[0.3, 0, -0.5], [0.3, 0, -0.5]],
                   [[0, 5, 3], [0, 0, 0]], True, 40)
    assert np.abs(sc.velocities - fp.velocities).max() < 1e-12
    assert np.abs(sc.angular_velocities - fp.angular_velocities).max() < 1e-9


def test_small_pour_matches_engine():
    """Same 900-sphere pour in both engines: bit-level agreement is lost within tens of steps
    (a granular gas amplifies rounding), so the bulk state is compared."""
    n, steps = 900, 4000
    pos, vel = pour_initial_state(n)
    sc = Scene(paper_materials(), dt=2e-5, skin=0.5 * RADIUS)
    for p in engine_box((-0.15, -0.15, 0.0), (0.15, 0.15, 1.0)):
        sc.add_wall(p)
    sc.add_bodies(sphere_template(RADIUS), pos, velocities=vel)
    fp = pour_box(n, threads=1)
    sc.run_steps(steps)
    fp.run(steps)
    m = fp.masses()[0]
    z_sc = sc.positions[:, 2].mean()
    z_fp = fp.diagnostics().zcm_m
    assert z_fp == pytest.approx(z_sc, rel=0.005)
    ke_sc = 0.5 * m * (sc.velocities ** 2).sum()
    assert fp.diagnostics().ke_J == pytest.approx(ke_sc, rel=0.25)
    # both beds stay in the box and above the floor
    for P in (sc.positions, fp.positions):
        assert P[:, 2].min() > 0.9 * RADIUS and np.abs(P[:, :2]).max() < 0.15


def test_scene_hands_over_to_fast_path():
    pos, vel = pour_initial_state(900)
    sc = Scene(paper_materials(), dt=2e-5, skin=0.5 * RADIUS)
    for p in engine_box((-0.15, -0.15, 0.0), (0.15, 0.15, 1.0)):
        sc.add_wall(p)
    sc.add_bodies(sphere_template(RADIUS), pos, velocities=vel)
    assert fastpath_reason(sc) is None
    fp = sphere_box_from_scene(sc, threads=1)
    ref = pour_box(900, threads=1)
    fp.run(300)
    ref.run(300)
    assert fp.dt == 2e-5 and fp.skin == pytest.approx(0.5 * RADIUS)
    assert np.abs(fp.positions - ref.positions).max() < 1e-12
    sc2 = Scene(paper_materials())
    sc2.add_bodies(paper_templates()["medium"], [[0.0, 0.0, 0.1]])
    assert "not a single centred sphere" in fastpath_reason(sc2)
