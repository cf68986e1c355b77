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

    def candidate(self) -> Candidate:
        return Candidate(self.effect, dict(self.fit), self.description, self.tests,
                         self.interacts)


# outlet of the throwing chamber, where the lab's coordinates start: the replayed flights start
# there, so the jet's slot is at the origin and blows along +x (the duct's axis); the slot is
# the duct's 60 mm height seen as a plane jet of half-width b0 = 30 mm (Rajaratnam 1976 ch. 2)
JET_GEOMETRY = {"b0": 0.03, "x0": 0.0, "z0": 0.0, "angle_deg": 0.0}

LIBRARY: dict[str, LibraryEntry] = {e.effect: e for e in (
    LibraryEntry(
        "quadratic_drag", {"cd": (0.8, 0.0, 5.0)}, {"cd_law": 0.0}, ("throw",), (),
        "Newton (quadratic) air drag on a tumbling stalk, F = -1/2 rho C_d A |v| v, "
        "C_d fitted (Crowe et al. 2011 eq. 4.20; mean projected area S/4)"),
    LibraryEntry(
        "linear_drag", {"b": (0.3, 0.0, 5.0)}, {}, ("throw",), (),
        "linear (Stokes-like) drag F = -m b v with a fitted rate b"),
    LibraryEntry(
        "air_jet", {"U0": (4.0, 0.0, 30.0)}, dict(JET_GEOMETRY), ("throw",), (),
        "air blown out of the throwing chamber: a plane turbulent jet from the outlet "
        "(Rajaratnam 1976) with drag relative to the air (one-way coupling), outlet speed U0 "
        "fitted"),
    LibraryEntry(
        "viscoelastic_restitution", {"x_ref": (0.01, 0.0, 0.18)}, {"v_ref": 2.62}, ("bounce",),
        ("stalk_steel_cr", "stalk_stalk_cr"),
        "restitution falling with impact speed, viscoelastic Hertz contacts (Schwager & "
        "Poeschel 1998), scaled to the calibrated e at 2.62 m/s"),
    LibraryEntry(
        "cohesion", {"k_coh": (5e4, 0.0, 2e6)}, {"walls": 1.0}, ("bounce",),
        ("stalk_steel_cr", "stalk_stalk_cr"),
        "cohesion of wet stalks, simplified JKR (LIGGGHTS sjkr): an attraction "
        "proportional to the contact area, strongest in slow impacts"),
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
