"""Materials and interaction pairs (SI units).

Defaults are the paper's Table 1 (King Grass stalk, Q235 steel; Rong 2014, Ma et al. 2020) and
the paper's calibrated contact set: stalk-steel static friction 0.372, stalk-steel restitution
0.656, stalk-stalk restitution 0.523, stalk-stalk static friction 0.393, stalk-stalk rolling
friction 0.072, stalk-steel rolling friction 0.144.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

from kgvision.errors import UserError

ROLLING_MODELS = {"none": 0, "cdt": 1, "epsd": 2}   # cdt = EDEM type A, epsd = EDEM type C
DAMPING_MAPS = {"edem": 0}   # the EDEM map is exact for Hertz contact (docs/kgsim.md)


@dataclass(frozen=True)
class Material:
    """An isotropic elastic material: shear modulus G [Pa], Poisson's ratio nu, density [kg/m^3]."""

    name: str
    shear_modulus: float
    poisson: float
    density: float

    @property
    def youngs_modulus(self) -> float:
        # isotropic elasticity: E = 2 G (1 + nu)
        return 2.0 * self.shear_modulus * (1.0 + self.poisson)

    def check(self) -> None:
        if not (self.shear_modulus > 0 and self.density > 0 and -1.0 < self.poisson < 0.5):
            raise UserError(f"material '{self.name}': need G > 0, density > 0, -1 < nu < 0.5, "
                            f"got G={self.shear_modulus}, nu={self.poisson}, rho={self.density}")


@dataclass(frozen=True)
class Interaction:
    """Contact coefficients of one pair of materials."""

    restitution: float
    friction: float            # coefficient of static friction (Coulomb limit of the Mindlin spring)
    rolling_friction: float    # dimensionless; torque = mu_r * R_eff * F_n (CDT / EPSD limit)

    def check(self, pair: str) -> None:
        if not (0.0 < self.restitution <= 1.0):
            raise UserError(f"interaction {pair}: restitution must be in (0, 1], got {self.restitution}")
        if self.friction < 0 or self.rolling_friction < 0:
            raise UserError(f"interaction {pair}: friction coefficients must be >= 0, got "
                            f"{self.friction}, {self.rolling_friction}")


def _key(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a <= b else (b, a)


@dataclass
class MaterialSet:
    """Materials by name, pair interactions, and the global contact-model choices.

    ``rolling``: "cdt" (EDEM type A, LIGGGHTS cdt), "epsd" (EDEM type C, Ai et al. 2011) or "none".
    ``damping_map``: "edem" (beta = ln e / sqrt(ln^2 e + pi^2), EDEM/LIGGGHTS); measured exact
    for Hertz contact (kgsim.contact.restitution), so no other map is offered.
    ``rolling_damping``: eta_r of the EPSD viscous part (Ai et al. 2011 use 0.3).
    """

    materials: dict[str, Material] = field(default_factory=dict)
    pairs: dict[tuple[str, str], Interaction] = field(default_factory=dict)
    rolling: str = "cdt"
    damping_map: str = "edem"
    rolling_damping: float = 0.3

    def add(self, m: Material) -> "MaterialSet":
        m.check()
        self.materials[m.name] = m
        return self

    def set_pair(self, a: str, b: str, inter: Interaction) -> "MaterialSet":
        inter.check(f"{a}-{b}")
        self.pairs[_key(a, b)] = inter
        return self

    def pair(self, a: str, b: str) -> Interaction:
        try:
            return self.pairs[_key(a, b)]
        except KeyError:
            raise UserError(f"no interaction defined for materials '{a}' and '{b}'") from None

    def names(self) -> list[str]:
        return list(self.materials)

    def index(self, name: str) -> int:
        try:
            return self.names().index(name)
        except ValueError:
            raise UserError(f"unknown material '{name}'; known: {self.names()}") from None

    def with_pair(self, a: str, b: str, **changes) -> "MaterialSet":
        """A copy with some coefficients of one pair changed (for calibration loops)."""
        new = MaterialSet(dict(self.materials), dict(self.pairs), self.rolling, self.damping_map,
                          self.rolling_damping)
        new.set_pair(a, b, replace(self.pair(a, b), **changes))
        return new

    def check(self) -> None:
        if self.rolling not in ROLLING_MODELS:
            raise UserError(f"rolling model '{self.rolling}' unknown; choose one of {list(ROLLING_MODELS)}")
        if self.damping_map not in DAMPING_MAPS:
            raise UserError(f"damping map '{self.damping_map}' unknown; choose one of {list(DAMPING_MAPS)}")
        for a in self.materials:
            for b in self.materials:
                self.pair(a, b)

    def to_dict(self) -> dict:
        return {"materials": [vars(m) for m in self.materials.values()],
                "pairs": [[a, b, vars(i)] for (a, b), i in self.pairs.items()],
                "rolling": self.rolling, "damping_map": self.damping_map,
                "rolling_damping": self.rolling_damping}

    @classmethod
    def from_dict(cls, d: dict) -> "MaterialSet":
        ms = cls(rolling=d["rolling"], damping_map=d["damping_map"],
                 rolling_damping=d.get("rolling_damping", 0.3))
        for m in d["materials"]:
            ms.add(Material(**m))
        for a, b, i in d["pairs"]:
            ms.set_pair(a, b, Interaction(**i))
        return ms


# Paper Table 1 (intrinsic parameters).
STALK = Material("stalk", shear_modulus=10.45e6, poisson=0.34, density=1090.0)
STEEL = Material("steel", shear_modulus=8.2e10, poisson=0.28, density=7850.0)

# The paper's calibrated contact parameters (abstract and section "Calibration").
PAPER = {
    "stalk_steel_csf": 0.372, "stalk_steel_cr": 0.656, "stalk_stalk_cr": 0.523,
    "stalk_stalk_csf": 0.393, "stalk_stalk_crf": 0.072, "stalk_steel_crf": 0.144,
}


def paper_materials(rolling: str = "cdt", damping_map: str = "edem", **overrides) -> MaterialSet:
    """The paper's stalk/steel set; ``overrides`` take the PAPER keys (e.g. stalk_stalk_crf=0.1)."""
    p = dict(PAPER)
    for k, v in overrides.items():
        if k not in p:
            raise UserError(f"unknown paper parameter '{k}'; known: {list(p)}")
        p[k] = float(v)
    ms = MaterialSet(rolling=rolling, damping_map=damping_map)
    ms.add(STALK).add(STEEL)
    ms.set_pair("stalk", "stalk", Interaction(p["stalk_stalk_cr"], p["stalk_stalk_csf"], p["stalk_stalk_crf"]))
    ms.set_pair("stalk", "steel", Interaction(p["stalk_steel_cr"], p["stalk_steel_csf"], p["stalk_steel_crf"]))
    # steel-steel never occurs (walls do not touch walls); defined so the table is complete
    ms.set_pair("steel", "steel", Interaction(p["stalk_steel_cr"], p["stalk_steel_csf"], p["stalk_steel_crf"]))
    ms.check()
    return ms
