"""Cell-list neighbour search: complete pair list, history carried across rebuilds."""
import numpy as np

from kgsim import Scene, paper_materials, sphere_template
from kgsim.engine import kernels as K
from kgsim.factory import Factory


def _scene(n=300, seed=2):
    sc = Scene(paper_materials(), gravity=(0, 0, 0))
    rng = np.random.default_rng(seed)
    P = rng.uniform(-0.04, 0.04, (n, 3))
    R = rng.uniform(0.003, 0.005, n)
    for p, r in zip(P, R):
        sc.add_body(sphere_template(float(r)), tuple(p))
    return sc


def test_pair_list_is_complete_and_history_follows_pairs():
    sc = _scene()
    a = sc.a
    ns = sc.n_spheres
    skin = 0.002
    cap = ns * ns // 2
    L = dict(nl_start=np.zeros(ns + 1, np.int64), nl_j=np.zeros(cap, np.int64), nl_h=np.zeros((cap, K.H)),
             o_start=np.zeros(ns + 1, np.int64), o_j=np.zeros(cap, np.int64), o_h=np.zeros((cap, K.H)))
    head, nxt = np.zeros(4 * ns, np.int64), np.zeros(ns, np.int64)
    args = lambda: (ns, a["s_pos"], a["s_rad"], a["s_body"], skin, head, nxt, L["nl_start"], L["nl_j"], L["nl_h"],
                    L["o_start"], L["o_j"], L["o_h"])
    n = K.build_pairs(*args())
    # brute force reference: all pairs closer than r_i + r_j + skin
    P, R = a["s_pos"], a["s_rad"]
    d = np.linalg.norm(P[:, None] - P[None], axis=2)
    ref = {(i, j) for i in range(ns) for j in range(i + 1, ns) if d[i, j] < R[i] + R[j] + skin}
    got = {(i, int(L["nl_j"][k])) for i in range(ns) for k in range(L["nl_start"][i], L["nl_start"][i + 1])}
    assert got == ref and n == len(ref) and n > 50
    # tag every pair's history, move the spheres a little, rebuild: tags follow their pairs
    for i in range(ns):
        for k in range(L["nl_start"][i], L["nl_start"][i + 1]):
            L["nl_h"][k] = i * 10000 + L["nl_j"][k]
    rng = np.random.default_rng(9)
    a["s_pos"] += rng.normal(0, 3e-4, a["s_pos"].shape)
    n2 = K.build_pairs(*args())
    kept = 0
    for i in range(ns):
        for k in range(L["nl_start"][i], L["nl_start"][i + 1]):
            j = int(L["nl_j"][k])
            if (i, j) in ref:
                assert np.all(L["nl_h"][k] == i * 10000 + j)
                kept += 1
            else:
                assert np.all(L["nl_h"][k] == 0)
    assert kept > 0.8 * n2
    # too small a list: a negative count and nothing changed
    assert K.build_pairs(ns, a["s_pos"], a["s_rad"], a["s_body"], skin, head, nxt, L["nl_start"],
                         L["nl_j"][:10], L["nl_h"][:10], L["o_start"], L["o_j"], L["o_h"]) == -n2


def test_lists_grow_on_demand():
    # a large skin lists far more pairs than the initial capacity (8 per sphere): the run
    # returns, the lists grow and the interrupted step resumes
    R = 0.004
    sc = Scene(paper_materials(), gravity=(0, 0, 0), skin=5 * R)
    g = np.arange(6) * 2.2 * R
    P = np.array([(x, y, z) for x in g for y in g for z in g])
    sc.add_bodies(sphere_template(R), P)
    sc.run_steps(3)
    n = int(sc.a["ip"][K.IP_NPAIRS])
    assert n > 8 * sc.n_spheres and len(sc.a["nl_j"]) >= n and sc.step == 3


def test_factory_rate_insertion():
    from kgsim import paper_templates
    T = list(paper_templates().values())
    sc = Scene(paper_materials())
    f = Factory(T, (-0.05, -0.05, 0.05), (0.05, 0.05, 0.1), seed=3)
    f.run_with_rate(sc, rate=200.0, total=15, t_end=0.1, batch_every=0.025)
    assert sc.n_bodies == 15 and abs(sc.time - 0.1) < sc.dt
