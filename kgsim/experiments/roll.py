"""Virtual rolling-onset test on the slope bench: ONE free stalk laid across the tilting plate.

The paper's slope test pins two stalks together "to prevent the stalk from rolling"
(kgsim.experiments.slope.pinned_pair). The same bench with one unpinned stalk laid across the
slope (its axis along the hinge) rolls before it slides when its static friction is high
enough; the plate angle at which it starts to roll measures the rolling friction.

kgsim's rolling friction is the constant directional torque ``tau = mu_r R* F_n`` against the
rolling direction (``kgsim.contact.rolling.cdt_torque``; EDEM "type A", LIGGGHTS ``cdt``:
Ai et al. 2011, Powder Technol. 206:269, model A). For a smooth cylinder of radius R the
gravity torque about its contact line, ``m g R sin(theta)``, exceeds the resisting torque
``mu_r R* m g cos(theta)`` at ``tan(theta) = mu_r R*/R``: ``R* = R`` on steel (k = 1); on two
stalks fixed to the plate as rails (sphere on sphere of one radius, ``R* = R/2``), k = 1/2.

The multi-sphere stalk is no cylinder. The medium template (kgsim/data/stalk_templates.json)
is a core sphere and four lobes of radius r = 4.5 mm at d = 4.5 mm from the axis: its cross
section is a rounded square that rests on two lobes. Tipping over the downhill lobe needs
``sin(theta) h = cos(theta) a`` plus the rolling torque of that lobe's contact, so
``tan(theta) = (a + mu_r r*) / h`` with ``a = d sin 45``, ``h = r + d cos 45``, and r* the
contact's effective radius (r on steel, r/2 on a stalk): an offset of tan(22.5 deg) = 0.414
and a slope 0.586 (steel) or 0.293 (stalk) in mu_r, not tan(theta) = k mu_r. What the DEM
gives is measured, not assumed: tan(theta) = 0.427 + 0.543 mu_r on steel, 0.439 + 0.274 mu_r
on the rails (docs/virtual_tests.md, "Rolling onset"; tests/kgsim/experiments/test_roll.py);
the sensitivity table's roll rows are the DEM's (bench/sensitivity_prior.py).

It rolls only where the contact's static friction holds it: ``mu_s > tan(theta_roll)`` (the
tangential force of a body at rest on a slope is ``m g sin(theta)`` against at most
``mu_s m g cos(theta)``); otherwise it slides first, and the run is a failure with that
reason, as is a stalk that never moves within ``max_deg``.

The bench is simulated in the plate's frame: the plate (and the rails) stay put and gravity
turns at the tilt rate about the hinge axis. The statics are those of a tilting plate; the
plate's rotation at a few deg/s adds a centripetal acceleration w^2 r ~ 1e-4 g and a tangential
one of the same order at the stalk, far below what moves it. It lets the rails be fixed bodies.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from kgvision.errors import MeasurementFailure, UserError
from kgvision.records import RollRecord

from . import _engine as E
from ._params import Params
from ._rot import quat_axis_angle, quat_mul, quat_rotate

SURFACES = ("steel", "stalk")
G = 9.81


@dataclass(frozen=True)
class RollConfig:
    """Rolling-onset settings. ``start_deg`` > 0 skips the tilt far below the onset (quick
    mode, ``kgsim.experiments.config_for``); the onset is where the stalk's rotation about its
    own axis passes ``roll_threshold_deg`` (a rocking stalk turns by a fraction of a degree);
    the run ends once it has turned ``stop_roll_deg`` or travelled ``stop_travel_mm``."""

    surface: str = "steel"
    template: str = "medium"
    tilt_rate_deg_s: float = 2.0
    start_deg: float = 0.0
    max_deg: float = 45.0
    settle_s: float = 0.15
    approach_rate_deg_s: float = 20.0   # from flat to start_deg, after settling flat
    roll_threshold_deg: float = 3.0
    stop_roll_deg: float = 30.0
    stop_travel_mm: float = 8.0
    sample_hz: float = 200.0
    rail_length_mm: float = 80.0
    # the rails' filling: the template's cross-section every rail_pitch_mm along the axis.
    # At the template's own pitch (6.75 mm for the medium stalk) the rail's top is a chain of
    # 1.5 mm deep valleys and the onset depends on where the stalk lies on it (sd 0.85 deg
    # over 5 placements, docs/virtual_tests.md); a third of it leaves 0.14 mm
    rail_pitch_mm: float = 2.25
    # the hand's placement errors: the stalk's turn about its axis and its yaw (sd, deg) and
    # its offset along the hinge (uniform, +- mm)
    turn_sd_deg: float = 2.0
    yaw_sd_deg: float = 2.0
    offset_mm: float = 1.0

    def __post_init__(self):
        if self.surface not in SURFACES:
            raise UserError(f"roll surface {self.surface!r}: expected one of {SURFACES}")
        if not 0 < self.tilt_rate_deg_s <= 30:
            raise UserError(f"roll tilt_rate_deg_s must be in (0, 30], got "
                            f"{self.tilt_rate_deg_s}")
        if not 0 <= self.start_deg < self.max_deg <= 80:
            raise UserError(f"roll start_deg {self.start_deg} and max_deg {self.max_deg}: "
                            "expected 0 <= start_deg < max_deg <= 80")


def rail(tpl, length_m: float, pitch_m: float, name: str = "rail"):
    """A long stalk: ``tpl``'s cross-section (its spheres at the middle axial station)
    repeated along the axis (body x) every ``pitch_m`` over ``length_m``: a stalk section
    glued to the plate, long enough for the free stalk to roll on (fixed: its mass does not
    enter)."""
    from kgsim.shapes import Template
    xs = np.unique(np.round(tpl.centers[:, 0], 9))
    pitch = float(pitch_m)
    sec = np.abs(tpl.centers[:, 0] - xs[len(xs) // 2]) < 1e-9
    n = max(int(round(length_m / pitch)), 2)
    stations = (np.arange(n) - (n - 1) / 2) * pitch
    centers = np.concatenate([tpl.centers[sec] + [x - xs[len(xs) // 2], 0.0, 0.0]
                              for x in stations])
    radii = np.concatenate([tpl.radii[sec]] * n)
    f = len(stations) * sec.sum() / len(tpl.radii)
    return Template(name=name, centers=centers, radii=radii,
                    mass_per_density=tpl.mass_per_density * f,
                    inertia_per_density=np.asarray(tpl.inertia_per_density) * f,
                    material=tpl.material, solid={"rail_of": tpl.name, "length_m": length_m})


def _axis_turn(q, q0) -> float:
    """Rotation (deg) about the world x axis (the stalk's axis, the hinge's direction) from
    orientation q0 to q: the angle of the relative rotation's x component."""
    w0, x0, y0, z0 = q0
    rel = quat_mul(q, np.array([w0, -x0, -y0, -z0]))
    return math.degrees(2.0 * math.atan2(rel[1], rel[0]))


def run_roll(config: RollConfig = RollConfig(), params: Params = Params(), seed: int = 0,
             run_id: str | None = None) -> RollRecord | MeasurementFailure:
    """Tilt the bench under one free stalk laid across the slope until it rolls; the onset.

    The hinge is the plate's lower edge (y = 0, along x); the plate rises on the +y side, so
    the stalk rolls toward -y. Returns a ``RollRecord`` (``source="sim"``) or a failure (it
    slid instead of rolling, or never moved).
    """
    t_wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    tpl = E.template(config.template)
    R = float(np.max(np.hypot(tpl.centers[:, 1], tpl.centers[:, 2]) + tpl.radii))
    templates = [tpl]
    L_plate = 0.30
    bench_tpl = None
    if config.surface == "stalk":
        bench_tpl = rail(tpl, config.rail_length_mm / 1000.0, config.rail_pitch_mm / 1000.0)
        templates.append(bench_tpl)
    bench = E.Bench(params, templates=templates)
    bench.plate((0.0, L_plate / 2, 0.0), (0.0, 0.0, 1.0), (0.125, L_plate / 2))
    # the stalk across the slope (body x = world x), turned about its axis so that two lobes
    # rest on the surface (45 deg for the four-lobed templates), plus the hand's errors
    turn = math.radians(45.0 + config.turn_sd_deg * rng.normal())
    yaw = math.radians(config.yaw_sd_deg * rng.normal())
    q = quat_mul(quat_axis_angle((0, 0, 1), yaw), quat_axis_angle((1, 0, 0), turn))
    body = quat_rotate(q, tpl.centers)
    y0 = 0.15 + rng.uniform(-0.01, 0.01)
    base_z = 0.0
    if bench_tpl is not None:
        # two rails along the slope (axes along y), their cross-section's top lobe up, a
        # stalk diameter plus a gap apart: the free stalk's end sections lie on them
        rq = quat_axis_angle((0, 0, 1), math.pi / 2)
        rbody = quat_rotate(rq, bench_tpl.centers)
        z_r = -float(np.min(rbody[:, 2] - bench_tpl.radii))
        half = 0.5 * (2 * R + 0.002)
        for x in (-half, half):
            bench.add_clump(bench_tpl, (x, y0, z_r), rq, fixed=True)
        rails_c = np.concatenate([rbody + [x, y0, z_r] for x in (-half, half)])
        rails_r = np.concatenate([bench_tpl.radii] * 2)
        # rest the stalk on the rails' top: its lowest sphere just touching the highest
        base_z = float(np.max(rails_c[:, 2] + rails_r))
    z0 = base_z - float(np.min(body[:, 2] - tpl.radii)) - 1e-5
    x0 = config.offset_mm / 1000.0 * rng.uniform(-1, 1)
    k = bench.add_clump(tpl, (x0, y0, z0), q)
    a0 = math.radians(config.start_deg)
    rate = math.radians(config.tilt_rate_deg_s)
    t_app = config.start_deg / config.approach_rate_deg_s
    t_slow = config.settle_s + t_app            # the slow tilt starts here

    def set_tilt(b):
        # the stalk settles on the flat plate (its rest does not depend on start_deg), the
        # plate is lifted quickly to start_deg, then slowly
        tt = b.time - config.settle_s
        th = (math.radians(config.approach_rate_deg_s) * min(max(tt, 0.0), t_app)
              + rate * max(tt - t_app, 0.0))
        b.scene.set_effect("gravity", gx=0.0, gy=-G * math.sin(th), gz=-G * math.cos(th))
        return th

    set_tilt(bench)
    ts, angs, turns, travel = [], [], [], []
    ref = {}

    def sample(b):
        pos, qq = b.position(k), b.quaternion(k)
        if b.time <= t_slow or "q" not in ref:
            ref["q"], ref["y"] = qq, pos[1]
        ts.append(b.time)
        angs.append(math.degrees(set_tilt(b)))
        # rolling downhill (-y) turns the stalk about +x by a positive angle
        turns.append(_axis_turn(qq, ref["q"]))
        travel.append((ref["y"] - pos[1]) * 1000.0)
        return abs(turns[-1]) > config.stop_roll_deg or abs(travel[-1]) > config.stop_travel_mm

    duration = t_slow + (config.max_deg - config.start_deg) / config.tilt_rate_deg_s
    bench.run(duration, every_s=1.0 / config.sample_hz, callback=sample)
    t, ang, turn_d, trav = (np.asarray(v) for v in (ts, angs, turns, travel))
    run_id = run_id or f"sim-roll-{config.surface}-s{seed}"
    prov = {"seed": seed, "params": params.to_dict(), "config": asdict(config),
            "template": tpl.name, "engine": E.engine_info(bench),
            "wall_s": time.perf_counter() - t_wall, "turn_deg": turn_d, "travel_mm": trav,
            "diameter_mm": 2000.0 * R}
    return classify_onset(t, ang, turn_d, trav, R * 1000.0, config, run_id, prov, t_slow)


def classify_onset(t, ang, turn_deg, travel_mm, radius_mm, config: RollConfig, run_id, prov,
                   t_slow: float):
    """The onset of rolling from the series (shared with the lab's analysis in spirit: the
    first sample where the turn about the axis passes ``roll_threshold_deg``, interpolated
    linearly), or a failure: the stalk slid (it travelled ``roll_threshold_deg`` of arc, in mm,
    with less than half that turn) or never moved."""
    cond = {"surface": config.surface}
    thr_mm = math.radians(config.roll_threshold_deg) * radius_mm
    settled = t > t_slow
    moved_turn = np.flatnonzero(settled & (np.abs(turn_deg) > config.roll_threshold_deg))
    moved_trav = np.flatnonzero(settled & (travel_mm > thr_mm))
    if len(moved_turn) == 0 and len(moved_trav) == 0:
        return MeasurementFailure(
            f"the stalk never rolls up to {config.max_deg:g} deg (turned at most "
            f"{np.max(np.abs(turn_deg)) if len(turn_deg) else 0:.2f} deg)", run_id, prov)
    i_turn = int(moved_turn[0]) if len(moved_turn) else len(t)
    i_trav = int(moved_trav[0]) if len(moved_trav) else len(t)
    if i_trav < i_turn or turn_deg[-1] < 0.5 * math.degrees(max(travel_mm[-1], 0) / radius_mm):
        return MeasurementFailure(
            f"the stalk slides instead of rolling at {ang[min(i_trav, len(t) - 1)]:.2f} deg "
            f"(travelled {travel_mm[-1]:.1f} mm, turned {turn_deg[-1]:.1f} deg): its static "
            "friction is below tan(onset)", run_id, prov)
    i = i_turn
    if i == 0 or not settled[i - 1]:
        return MeasurementFailure("the stalk rolls before the plate tilts (placed off its "
                                  "rest)", run_id, prov)
    a, b = abs(turn_deg[i - 1]), abs(turn_deg[i])
    w = (config.roll_threshold_deg - a) / (b - a) if b > a else 1.0
    t_on = float(t[i - 1] + w * (t[i] - t[i - 1]))
    a_on = float(ang[i - 1] + w * (ang[i] - ang[i - 1]))
    u = config.tilt_rate_deg_s / config.sample_hz / math.sqrt(12)
    return RollRecord(run_id=run_id, source="sim", conditions=cond, provenance=prov,
                      roll_onset_deg=a_on, roll_onset_deg_u=u, t_onset_s=t_on,
                      t_s=t, plate_angle_deg=ang)
