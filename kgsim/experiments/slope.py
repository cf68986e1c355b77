"""Virtual inclined-plane test (paper Fig. 3, Eq. 1, Table 2).

Two stalks joined by a pin so they cannot roll (paper: "two sections of stalk were connected in
series with pins") lie on a steel plate that tilts slowly from 0 deg about a horizontal hinge.
The pinned pair is modelled as one rigid clump of two stalk segments side by side (axes
parallel, touching), which is what the pin does: it removes the pair's rolling. The plate angle
at the onset of sliding (the pair's slip along the plate exceeds ``slip_threshold_mm``) gives
``angle_deg`` and ``mu = tan(angle)`` (paper Eq. 1).

Orientation (axes of the stalks relative to the slope): ``transverse`` across the slope
(horizontal, the direction in which a single stalk would roll), ``longitudinal`` along the
slope, ``oblique`` at 45 deg.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from kgvision.errors import MeasurementFailure, UserError
from kgvision.records import SlopeRecord

from . import _engine as E
from ._params import Params
from ._rot import quat_axis_angle, quat_mul, quat_rotate
from ._series import onset_of_sliding

ORIENTATIONS = {"transverse": 0.0, "longitudinal": 90.0, "oblique": 45.0}


@dataclass(frozen=True)
class SlopeConfig:
    """Tilting-plate settings. The paper gives no rate ("slowly lift one side ... by pulling
    rope"): 2 deg/s is used, slow enough that the onset angle does not depend on it (see
    docs/virtual_tests.md). ``start_deg`` > 0 skips the part of the tilt far below the onset
    (the pair sticks there whatever happens); quick mode uses it."""

    orientation: str = "transverse"
    template: str = "medium"
    tilt_rate_deg_s: float = 2.0
    start_deg: float = 0.0
    max_deg: float = 45.0
    settle_s: float = 0.15
    slip_threshold_mm: float = 0.5
    stop_slide_mm: float = 2.5          # end the run once the pair has slid this far
    sample_hz: float = 200.0

    def __post_init__(self):
        if self.orientation not in ORIENTATIONS:
            raise UserError(f"slope orientation {self.orientation!r}: expected one of "
                            f"{tuple(ORIENTATIONS)}")
        if not 0 < self.tilt_rate_deg_s <= 30:
            raise UserError(f"slope tilt_rate_deg_s must be in (0, 30], got "
                            f"{self.tilt_rate_deg_s}")


def pinned_pair(tpl, name: str = "pinned_pair"):
    """One rigid clump of two copies of ``tpl`` side by side (offset one diameter along the
    body y axis), with the mass properties of the two solids: twice the mass, inertia by the
    parallel-axis theorem (Steiner) about the common centre of mass."""
    from kgsim.shapes import Template
    D = 2.0 * float(np.max(np.hypot(tpl.centers[:, 1], tpl.centers[:, 2]) + tpl.radii))
    off = np.array([0.0, D / 2, 0.0])
    centers = np.concatenate([tpl.centers + off, tpl.centers - off])
    radii = np.concatenate([tpl.radii, tpl.radii])
    V = tpl.mass_per_density
    Ixx, Iyy, Izz = tpl.inertia_per_density
    d2 = (D / 2) ** 2
    inertia = 2 * np.array([Ixx + V * d2, Iyy, Izz + V * d2])
    return Template(name=name, centers=centers, radii=radii, mass_per_density=2 * V,
                    inertia_per_density=inertia, material=tpl.material, solid={"pair_of": tpl.name})


def run_slope(config: SlopeConfig = SlopeConfig(), params: Params = Params(), seed: int = 0,
              run_id: str | None = None) -> SlopeRecord | MeasurementFailure:
    """Tilt the plate under a pinned pair until it slides; the onset angle and ``mu``.

    The hinge is the plate's lower edge (y = 0, along x); the plate rises on the +y side, so the
    pair slides toward -y. Returns a ``SlopeRecord`` (``source="sim"``) or a failure.
    """
    t_wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    base = E.template(config.template)
    pair = pinned_pair(base)
    # lay the pair flat: body x = stalk axes; yaw turns the axes from across the slope (x)
    # toward along it (y); the seed adds a small random yaw and position (placement by hand)
    yaw = math.radians(ORIENTATIONS[config.orientation] + rng.normal(0, 2.0))
    q = quat_axis_angle((0, 0, 1), yaw)
    body = quat_rotate(q, pair.centers)
    z0 = -float(np.min(body[:, 2] - pair.radii)) - 1e-5      # resting with a tiny overlap
    L_plate = 0.30
    p0 = np.array([rng.uniform(-0.01, 0.01), 0.15 + rng.uniform(-0.01, 0.01), z0])
    bench = E.Bench(params, templates=[pair])
    a0 = math.radians(config.start_deg)
    plate = bench.tilting_plate(hinge_point=(0.0, 0.0, 0.0), hinge_axis=(1.0, 0.0, 0.0),
                                length=L_plate, width=0.25, angle0=a0,
                                rate=math.radians(config.tilt_rate_deg_s),
                                t_start=config.settle_s)
    # place the pair on the plate at its initial angle (rotated about the hinge)
    qa = quat_axis_angle((1, 0, 0), a0)
    k = bench.add_clump(pair, quat_rotate(qa, p0), quat_mul(qa, q))
    ts, angs, slips = [], [], []
    ref = {}

    def sample(b):
        ang = b.wall_angle(plate)
        # the pair's position in the plate's frame: rotate back about the hinge
        pos = quat_rotate(quat_axis_angle((1, 0, 0), -ang), b.position(k))
        if b.time <= config.settle_s or "y" not in ref:
            ref["y"] = pos[1]
        ts.append(b.time)
        angs.append(math.degrees(ang))
        slips.append((ref["y"] - pos[1]) * 1000.0)       # downhill positive, mm
        return slips[-1] > max(config.stop_slide_mm, 2 * config.slip_threshold_mm)

    duration = config.settle_s + (config.max_deg - config.start_deg) / config.tilt_rate_deg_s
    bench.run(duration, every_s=1.0 / config.sample_hz, callback=sample)
    t, ang, slip = np.asarray(ts), np.asarray(angs), np.asarray(slips)
    run_id = run_id or f"sim-slope-{config.orientation}-s{seed}"
    cond = {"orientation": config.orientation}
    prov = {"seed": seed, "params": params.to_dict(), "config": asdict(config),
            "template": pair.name, "n_spheres": int(len(pair.radii)),
            "engine": E.engine_info(bench), "wall_s": time.perf_counter() - t_wall,
            "slip_mm": slip,
            "diameter_mm": 2000.0 * float(np.max(np.hypot(base.centers[:, 1], base.centers[:, 2])
                                                 + base.radii))}
    on = onset_of_sliding(t, ang, slip, config.slip_threshold_mm)
    if not on:
        return MeasurementFailure(on.message, run_id, prov)
    t_on, a_on = on
    # resolution of the onset: the angle swept between samples
    u = config.tilt_rate_deg_s / config.sample_hz / math.sqrt(12)
    mu = math.tan(math.radians(a_on))
    return SlopeRecord(run_id=run_id, source="sim", conditions=cond, provenance=prov,
                       angle_deg=a_on, angle_deg_u=u, mu=mu,
                       mu_u=u * math.pi / 180 / math.cos(math.radians(a_on)) ** 2,
                       t_onset_s=t_on, t_s=t, plate_angle_deg=ang)
