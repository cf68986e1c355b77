"""The library of candidate physical effects that ``kg diagnose`` tries.

Each candidate is a ``kgsim.effects`` plug-in (the same kernel the DEM runs) with the
parameters the diagnosis fits (start, low, high), those it holds fixed (the bench's geometry),
the bench tests it can change, the baseline parameters it interacts with (re-tuned with it)
and a short physical description. ``magnus_lift`` is deliberately not a candidate: it makes a
lab whose effect the library does not hold.

A user effect loaded with ``--effects FILE`` becomes a candidate too (:func:`user_candidate`):
its parameters are fitted within their declared bounds, except those whose bounds are equal.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from kgvision.errors import UserError
from pipelines.diagnose import Candidate


@dataclass(frozen=True)
class LibraryEntry:
    effect: str                          # kgsim.effects name
    fit: dict                            # param -> (x0, lo, hi)
    fixed: dict = field(default_factory=dict)
    tests: tuple = ()
    interacts: tuple = ()                # baseline parameters re-tuned with it
    description: str = ""
    physics: str = ""                    # drag, jet, restitution, ...: a family shares it
    shape: Callable | None = None        # fitted parameters -> how the shape departs

    def candidate(self) -> Candidate:
        return Candidate(self.effect, dict(self.fit), self.description, self.tests,
                         self.interacts, self.physics or self.effect, self.shape)


# outlet of the throwing chamber, where the lab's coordinates start: the replayed flights start
# there, so the jet's slot is at the origin and blows along +x (the duct's axis); the slot is
# the duct's 60 mm height seen as a plane jet of half-width b0 = 30 mm (Rajaratnam 1976 ch. 2)
JET_GEOMETRY = {"b0": 0.03, "x0": 0.0, "z0": 0.0, "angle_deg": 0.0}

# the library's fixed jet: the speed halves where 2.47 sqrt(b0 / s) = 1/2 (Rajaratnam 1976),
# its half-velocity half-width at the outlet is b0 / 2
JET_HALF_SPEED_M = JET_GEOMETRY["b0"] * (2.47 / 0.5) ** 2
JET_HALF_WIDTH_M = JET_GEOMETRY["b0"] / 2


def jet_shape(p: dict) -> str:
    """How a fitted outlet flow departs from the library's jet (empty: it does not, within
    a factor 1.4 in decay length and 2 in width; the decay law is said where the fitted q is
    far from a round jet's 1)."""
    L, w = p.get("L", JET_HALF_SPEED_M), p.get("w", JET_HALF_WIDTH_M)
    parts = []
    if L < JET_HALF_SPEED_M / 1.4:
        parts.append(f"decaying faster than the library's jet (its speed halves {L:.2f} m "
                     f"from the outlet, the library's {JET_HALF_SPEED_M:.2f} m)")
    elif L > JET_HALF_SPEED_M * 1.4:
        parts.append(f"decaying more slowly than the library's jet (its speed halves "
                     f"{L:.2f} m from the outlet, the library's {JET_HALF_SPEED_M:.2f} m)")
    q = p.get("q", 1.0)
    if q < 0.5:
        parts.append(f"its speed falling off nearly exponentially with distance (as "
                     f"distance^(-1/q), q = {q:.2f}; a free round jet's q is 1)")
    elif q > 1.5:
        parts.append(f"its speed falling off as slowly as a plane jet's (as distance^(-1/q), "
                     f"q = {q:.2f})")
    if w > 2 * JET_HALF_WIDTH_M:
        parts.append(f"wider ({1000 * w:.0f} mm half-width at the outlet, the library's "
                     f"{1000 * JET_HALF_WIDTH_M:.0f} mm)")
    elif w < JET_HALF_WIDTH_M / 2:
        parts.append(f"narrower ({1000 * w:.0f} mm half-width at the outlet, the library's "
                     f"{1000 * JET_HALF_WIDTH_M:.0f} mm)")
    return ("an outlet air flow, " + ", ".join(parts)) if parts else ""


def drag_shape(p: dict) -> str:
    n = p.get("n", 2.0)
    if abs(n - 2.0) < 0.3:
        return ""
    way = "more slowly" if n < 2 else "faster"
    return (f"an air drag growing {way} than the square of the speed (exponent {n:.2f}; "
            "Newton's 2)")


def restitution_shape(p: dict) -> str:
    a = p.get("a", 0.0)
    if abs(a) < 0.02:
        return ""
    way = "falling" if a > 0 else "rising"
    return f"a restitution {way} with impact speed as v^{-a:+.2f}"


# the fixed forms first, then the families: where the data cannot tell a family from a fixed
# form (BIC within 2, the same number of parameters) the library's named physics is said
LIBRARY: dict[str, LibraryEntry] = {e.effect: e for e in (
    LibraryEntry(
        "quadratic_drag", {"cd": (0.8, 0.0, 5.0)}, {"cd_law": 0.0}, ("throw",), (),
        "Newton (quadratic) air drag on a tumbling stalk, F = -1/2 rho C_d A |v| v, "
        "C_d fitted (Crowe et al. 2011 eq. 4.20; mean projected area S/4)", "drag"),
    LibraryEntry(
        "linear_drag", {"b": (0.3, 0.0, 5.0)}, {}, ("throw",), (),
        "linear (Stokes-like) drag F = -m b v with a fitted rate b", "drag"),
    LibraryEntry(
        "air_jet", {"U0": (4.0, 0.0, 30.0)}, dict(JET_GEOMETRY), ("throw",), (),
        "air blown out of the throwing chamber: a plane turbulent jet from the outlet "
        "(Rajaratnam 1976) with drag relative to the air (one-way coupling), outlet speed U0 "
        "fitted", "jet"),
    LibraryEntry(
        "viscoelastic_restitution", {"x_ref": (0.01, 0.0, 0.18)}, {"v_ref": 2.62}, ("bounce",),
        ("stalk_steel_cr", "stalk_stalk_cr"),
        "restitution falling with impact speed, viscoelastic Hertz contacts (Schwager & "
        "Poeschel 1998), scaled to the calibrated e at 2.62 m/s", "restitution"),
    LibraryEntry(
        "cohesion", {"k_coh": (5e4, 0.0, 2e6)}, {"walls": 1.0}, ("bounce",),
        ("stalk_steel_cr", "stalk_stalk_cr"),
        "cohesion of wet stalks, simplified JKR (LIGGGHTS sjkr): an attraction "
        "proportional to the contact area, strongest in slow impacts", "cohesion"),
    LibraryEntry(
        "power_drag", {"cd": (1.0, 0.0, 10.0), "n": (2.0, 0.5, 3.0)}, {"v_ref": 3.0},
        ("throw",), (),
        "air drag with a fitted law, F ~ C_d |v|^n (n = 2 Newton, 1 linear), C_d at 3 m/s",
        "drag", drag_shape),
    LibraryEntry(
        "outlet_jet", {"U0": (6.0, 0.0, 60.0), "L": (0.3, 0.02, 2.0), "w": (0.04, 0.005, 0.3),
                       "cd": (1.0, 0.0, 5.0), "q": (1.0, 0.0, 2.0)},
        {}, ("throw",), (),
        "air blown out of the throwing chamber as a family: core speed U0, the distance L at "
        "which its speed halves, its decay law (speed ~ distance^(-1/q): q = 1 a round jet, 2 "
        "a plane jet, 0 exponential) and its width w fitted, drag relative to the air", "jet",
        jet_shape),
    LibraryEntry(
        "power_restitution", {"a": (0.0, -0.6, 0.8)}, {"v_ref": 2.62}, ("bounce",),
        ("stalk_steel_cr", "stalk_stalk_cr"),
        "restitution as a fitted function of impact speed, e = e_cal (v / 2.62 m/s)^(-a)",
        "restitution", restitution_shape),
)}


def candidates(names=None, tests_present=None, extra: dict | None = None) -> list[Candidate]:
    """Candidates to try: ``names`` (None: the whole library plus ``extra``), only those that
    change a test present in the lab (``tests_present``)."""
    lib = {**LIBRARY, **(extra or {})}
    if names is None:
        chosen = list(lib)
    else:
        chosen = list(names)
        bad = [n for n in chosen if n not in lib]
        if bad:
            raise UserError(f"--candidates: unknown candidate(s) {', '.join(bad)}; the "
                            f"library holds {', '.join(sorted(lib))}")
    out = []
    for n in chosen:
        e = lib[n]
        if tests_present is not None and not set(e.tests) & set(tests_present):
            continue
        out.append(e.candidate())
    return out


def fixed_params(extra: dict | None = None) -> dict:
    """Per candidate, the parameters held fixed when it is switched on."""
    return {n: dict(e.fixed) for n, e in {**LIBRARY, **(extra or {})}.items()}


def user_candidate(effect) -> LibraryEntry:
    """A library entry for a user's ``kgsim.effects.Effect`` (``--effects FILE``)."""
    fit, fixed = {}, {}
    for p in effect.params:
        lo, hi = p.bounds
        if hi > lo:
            x0 = min(max(p.default, lo), hi)
            fit[p.name] = (x0, lo, hi)
        else:
            fixed[p.name] = lo
    if not fit:
        raise UserError(f"effect '{effect.name}': no parameter with a range to fit")
    return LibraryEntry(effect.name, fit, fixed, tuple(effect.tests) or ("throw", "bounce"),
                        (), effect.description)
