"""Two- and three-parameter outlet jets between the library's ``air_jet`` (U0 fitted) and
its ``outlet_jet`` family (five fitted): user effects for ``bench/diagnose_hidden.py
--user-effects bench/jet_rungs.py --each`` (docs/diagnosis.md, "A middle rung for the air
jet"). Each is the kernel of a library jet with some parameters held (bounds equal: a user
candidate fits only the parameters with a range, ``pipelines.effects_library.user_candidate``).
Tried, not kept in the library.

* ``rung_slot_width``: ``air_jet`` (Rajaratnam 1976 ch. 2, plane jet) with its slot width b0
  fitted too: the similarity solution's one length, which sets the decay (the speed halves
  24.4 b0 from the outlet) and the width (b0 / 2 + 0.1 s) together.
* ``rung_round_decay``: ``outlet_jet`` with U0 and its decay length L fitted, a round free
  jet's centreline law u_m = U0 / (1 + s / L) (q = 1; Pope 2000, Turbulent Flows, eq. 5.6,
  the virtual origin folded into L), the library's 15 mm half-width at the outlet, C_d 1.
* ``rung_plane_decay``: the same with a plane jet's law, u_m ~ (1 + 3 s / L)^(-1/2) (q = 2).
* ``rung_round_decay_w30``: ``rung_round_decay`` with the half-width at the outlet the
  duct's 30 mm half-height.
* ``rung_cd``: ``air_jet`` with the stalk's C_d fitted too (as ``quadratic_drag`` fits it).
* ``rung_round_decay_width``: ``rung_round_decay`` with the width fitted too (three).
"""
from kgsim.effects import Effect, Param
from kgsim.effects.air_jet import body_air_jet
from kgsim.effects.air_jet_family import body_outlet_jet


def _held(name, v):
    return Param(name, v, (v, v))


_AIR = (_held("rho_air", 1.205), _held("rho_p", 1090.0), _held("kappa", 1.395))


def _plane(name, b0_free: bool, cd_free: bool) -> Effect:
    b0 = Param("b0", 0.03, (0.005, 0.3), "m") if b0_free else _held("b0", 0.03)
    cd = Param("cd", 1.0, (0.0, 5.0)) if cd_free else _held("cd", 1.0)
    return Effect(name=name, kind="body", kernel=body_air_jet,
                  params=(Param("U0", 4.0, (0.0, 30.0), "m/s"), b0, _held("x0", 0.0),
                          _held("z0", 0.0), _held("angle_deg", 0.0), cd) + _AIR,
                  description=f"{name}: the library's plane jet, "
                              f"{'slot width' if b0_free else 'C_d'} fitted with U0",
                  tests=("throw",))


def _decay(name, q: float, w: float, w_free: bool = False) -> Effect:
    wp = Param("w", w, (0.005, 0.3), "m") if w_free else _held("w", w)
    return Effect(name=name, kind="body", kernel=body_outlet_jet,
                  params=(Param("U0", 4.0, (0.0, 30.0), "m/s"), Param("L", 0.73, (0.02, 2.0), "m"),
                          wp, _held("cd", 1.0), _held("q", q)) + _AIR,
                  description=f"{name}: centreline decay law q = {q:g}, U0 and L fitted",
                  tests=("throw",))


EFFECTS = [
    _plane("rung_slot_width", True, False),
    _decay("rung_round_decay", 1.0, 0.015),
    _decay("rung_plane_decay", 2.0, 0.015),
    _decay("rung_round_decay_w30", 1.0, 0.03),
    _plane("rung_cd", False, True),
    _decay("rung_round_decay_width", 1.0, 0.015, w_free=True),
]
