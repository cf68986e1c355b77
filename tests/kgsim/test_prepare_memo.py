"""Scene._prepare's memo: a scene stepped in many short run_steps calls, with its materials,
effects, walls and bodies changed between them (in place too), ends in the state, bit for
bit, of the same scene with the step set-up redone on every call."""
import numpy as np

from kgsim import Scene, paper_materials, paper_templates, sphere_template
from kgsim.geometry import Plane, Plate
from kgsim.materials import Interaction

STATE = ("b_pos", "b_q", "b_vel", "b_L", "b_omega")


def _scene():
    sc = Scene(paper_materials())
    sc.add_wall(Plane((0, 0, 0), (0, 0, 1), "steel"))
    T = paper_templates()
    # two stalks and a sphere arriving on the floor and on each other: contacts from the start
    sc.add_bodies([T["medium"], T["small"]], [(0.0, 0.0, 0.0091), (0.002, 0.001, 0.0242)],
                  [(1, 0, 0, 0), (1, 0, 0, 0.05)], [(0, 0, -1.0), (0.1, 0, -1.5)])
    sc.add_body(sphere_template(0.0045), (-0.03, 0.0, 0.0046), velocity=(0.3, 0, -0.8))
    return sc


def _changes(sc, k):
    """The k-th change between two pieces of the run."""
    if k == 0:      # the MaterialSet changed in place
        sc.materials.set_pair("stalk", "steel", Interaction(0.35, 0.6, 0.2))
    elif k == 1:    # an effect's value list changed in place
        sc.effects["gravity"][2] = -4.0
    elif k == 2:
        sc.set_effect("gravity", gx=0.5, gy=0.0, gz=-9.81)
    elif k == 3:
        sc.add_wall(Plate((0.012, 0.0, 0.01), (0.0, 0.02, 0.0), (0.0, 0.0, 0.01), "steel"))
    elif k == 4:    # a smaller sphere mid-run: the step is kept, the set-up redone
        sc.add_body(sphere_template(0.003), (0.04, 0.0, 0.0031), velocity=(0, 0, -0.5))
    elif k == 5:
        sc.vmax = 50.0


def _run(fresh: bool, change: bool = True):
    sc = _scene()
    for k in range(7):
        for _ in range(15):
            if fresh:
                sc._prep_key = None          # the set-up redone on every call
            sc.run_steps(9)
        if change:
            _changes(sc, k)
    return sc


def test_stepped_in_pieces_with_changes_is_the_fresh_state(monkeypatch):
    ref = _run(fresh=True)
    calls = []
    setup = Scene._prepare_setup

    def counted(self):
        calls.append(self.step)
        return setup(self)
    monkeypatch.setattr(Scene, "_prepare_setup", counted)
    memo = _run(fresh=False)
    for k in STATE:
        assert np.array_equal(memo.a[k], ref.a[k]), k
    assert np.array_equal(memo.a["pp"], ref.a["pp"]) and np.array_equal(memo.a["EP"], ref.a["EP"])
    # the set-up ran at the start and after each change of what it reads (materials,
    # effects twice, the new sphere, vmax; the wall is not read), not on each of the 105 calls
    assert calls == [0, 135, 270, 405, 675, 810], calls
    # the changes did change the motion (else the comparison above could not fail)
    plain = _run(fresh=True, change=False)
    assert not np.array_equal(plain.a["b_pos"][:3], memo.a["b_pos"][:3])
    assert memo.a["pp"][0, 1, 5] == 0.35      # the stalk-steel restitution set in place
