"""Scalar contact kernels, one family per file (normal, damping, tangential, rolling).

Every kernel is ``@njit(cache=True)``, takes scalars and returns a scalar or a tuple of scalars,
so the general engine (kgsim.engine) and the sphere fast path (kgsim.fastpath) share the physics.
"""
from kgsim.contact.normal import effective_moduli, effective_radius, effective_mass, hertz_normal
from kgsim.contact.damping import beta_edem, damping_coefficient
from kgsim.contact.tangential import mindlin_stiffness, tangential_force
from kgsim.contact.rolling import cdt_torque, epsd_torque, epsd_stiffness, epsd_damping

__all__ = ["effective_moduli", "effective_radius", "effective_mass", "hertz_normal",
           "beta_edem", "damping_coefficient",
           "mindlin_stiffness", "tangential_force", "cdt_torque", "epsd_torque",
           "epsd_stiffness", "epsd_damping"]
