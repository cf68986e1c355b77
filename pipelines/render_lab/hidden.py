"""Lab folders made by the DEM with an effect the baseline model lacks (``kg synth --hidden``).

The folder is an ordinary lab folder (runs.csv, media, truth.csv): nothing in it names the
effect. Run ids, media names and columns are those of any lab; the effect and its parameters
are returned to the caller (and printed by ``kg synth``) but never written into the folder.

What is simulated, with the hidden effect switched on in ``kgsim``:

* throws: stalks leave the outlet with launch states drawn around the bench's launch law
  (speed ``eta * omega * R`` of the throwing plate's rim, angle and spin scattered run to run)
  and fly through the DEM (``kgsim.experiments.fly``: gravity plus the body-force effects) to
  the landing level; the frames are rendered at several rpm so the launch state and the
  trajectory can be measured.
* bounces: a stalk dropped nearly level (the lab's protocol: axis horizontal, a few degrees of
  hand tilt) from several release heights (100-700 mm by default), so a velocity dependence
  of the restitution shows, through the DEM bounce test (``kgsim.experiments.run_bounce``).

The media are kept small (narrow bounce frames at 1.2 mm/px, mp4) so a fixed folder fits in
about a megabyte.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision.errors import UserError

from kgvision.synth import (BounceCamera, BounceRun, Motion, StalkShape,
                            ThrowCamera, ThrowRun, write_lab)
from .from_dem import bounce_motion_of, landing_crossing

# the bench's launch law: the stalk leaves the rim of a 100 mm throwing plate at a fraction
# eta of the rim speed (chosen so the paper's 400-700 rpm give 2-3.7 m/s, the speeds
# kg measure reads from the paper-like sample_media throws)
PLATE_RADIUS_M = 0.100
ETA = 0.5
LAUNCH_ANGLE_DEG = 14.0
DROP_MM = 300.0
SPIN_RAD_S = 50.0
BOUNCE_FPS = 250.0
BOUNCE_TILT_SD_DEG = 0.3      # a drop jig holds the stalk level; what is left of hand tilt


@dataclass(frozen=True)
class HiddenSpec:
    effect: str | None
    values: dict

    def label(self) -> str:
        if self.effect is None:
            return "none"
        kv = ",".join(f"{k}={v:g}" for k, v in self.values.items())
        return self.effect + (f":{kv}" if kv else "")


def parse_hidden(text: str | None) -> HiddenSpec:
    """``EFFECT[:param=value,...]`` (``none`` for a folder without a hidden effect)."""
    if text is None or text.strip().lower() in ("", "none"):
        return HiddenSpec(None, {})
    from kgsim.effects import get

    name, _, rest = text.strip().partition(":")
    eff = get(name.strip())                       # UserError naming the known effects
    values = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        k, eq, v = item.partition("=")
        if not eq:
            raise UserError(f"--hidden {text!r}: expected param=value after ':', got {item!r}")
        try:
            values[k.strip()] = float(v)
        except ValueError:
            raise UserError(f"--hidden {text!r}: parameter {k.strip()!r}: expected a number, "
                            f"got {v!r}") from None
    eff.check_values(values)                      # unknown names, bounds
    return HiddenSpec(eff.name, values)


def _params_with(spec: HiddenSpec, params=None):
    from kgsim.experiments import Params

    p = params if params is not None else Params()
    if isinstance(p, dict):
        p = Params.from_dict(p)
    if spec.effect is None:
        return p
    return p.replace(effects=tuple(p.effects) + ((spec.effect, spec.values),))


def throw_launches(rpms, per_rpm: int, rng, spin_z: float | None = None):
    """Launch states (``kgsim.experiments.LaunchState``) drawn around the bench's launch law.

    ``spin_z`` fixes the spin about the camera axis (rad/s, lab z); else it is scattered
    15 % around ``SPIN_RAD_S`` (the stalk rolls off the vane's tip: the same sense of spin
    every throw, a backspin seen from the camera)."""
    from kgsim.experiments import LaunchState

    out = []
    for rpm in rpms:
        for j in range(per_rpm):
            v = ETA * 2 * math.pi * rpm / 60 * PLATE_RADIUS_M * (1 + 0.03 * rng.standard_normal())
            a = math.radians(LAUNCH_ANGLE_DEG + 2.0 * rng.standard_normal())
            wz = spin_z if spin_z is not None else SPIN_RAD_S * (1 + 0.15 * rng.standard_normal())
            out.append((rpm, j, LaunchState(pos_mm=(0.0, 0.0, 0.0),
                                            vel_mps=(v * math.cos(a), v * math.sin(a), 0.0),
                                            spin_rad_s=(0.0, 0.0, wz))))
    return out


def hidden_runs(spec: HiddenSpec, tests=("throw", "bounce"), seed: int = 0, params=None,
                rpms=(400, 500, 600, 700), throws_per_rpm: int = 3,
                heights=(100, 225, 350, 475, 600), bounces_per_height: int = 1,
                surfaces=("steel",), spin_z: float | None = None):
    """Simulate the trials; returns ``(runs, truths)`` (kgvision.synth run specs, truth rows)."""
    from kgsim import experiments as X
    from kgsim.experiments.bounce import BounceConfig

    p = _params_with(spec, params)
    rng = np.random.default_rng([seed, 5])
    runs, truths = [], {}
    if "throw" in tests:
        cam = ThrowCamera(drop_mm=DROP_MM)
        for rpm, j, ls in throw_launches(rpms, throws_per_rpm, rng, spin_z):
            rid = f"throw_{rpm:g}_{j + 1}"
            rec = X.fly([ls], p, drop_mm=DROP_MM + 40.0, fps=2000.0, run_id=rid)
            if not rec:
                continue
            t, x, y = (np.asarray(v, float) for v in (rec.t_s, rec.x_mm, rec.y_mm))
            if x.max() > (cam.width_px - cam.outlet_x_px - 20) * cam.mm_per_px:
                continue                                   # leaves the camera's view
            ang = math.degrees(rng.uniform(0, 2 * math.pi)) + np.degrees(ls.spin_rad_s[2] * t)
            runs.append(ThrowRun(run_id=rid, rpm=float(rpm), motion=Motion(t, x, y, ang),
                                 camera=cam, shape=StalkShape(24.0, 18.3), media="mp4"))
            truths[rid] = {"distance_mm": landing_crossing(x, y, DROP_MM)} | {
                "launch_speed_mps": float(math.hypot(*ls.vel_mps[:2])),
                "launch_angle_deg": float(math.degrees(math.atan2(ls.vel_mps[1],
                                                                  ls.vel_mps[0])))}
    if "bounce" in tests:
        for surf in surfaces:
            for h in heights:
                for k in range(bounces_per_height):
                    rid = f"bounce_{surf}_{h:g}_{k + 1}"
                    tilt = float(rng.normal(0.0, BOUNCE_TILT_SD_DEG))
                    cfg = BounceConfig(H0_mm=float(h), surface=surf, orientation=(tilt, 0.0),
                                       after_contact_s=_after_contact_s(h))
                    rec = X.run_bounce(cfg, p, seed=seed * 1000 + k, run_id=rid)
                    if not rec:
                        continue
                    pv = rec.provenance
                    m = bounce_motion_of(rec)
                    cam = _bounce_camera(h, rng)
                    runs.append(BounceRun(run_id=rid, surface=surf, release_height_mm=float(h),
                                          shape=StalkShape(24.0, pv["diameter_mm"]), motion=m,
                                          camera=cam, media="mp4"))
                    truths[rid] = {"H0_mm": rec.H0_mm, "H1_mm": rec.H1_mm, "e": rec.e}
    return runs, truths


def _after_contact_s(h_mm: float) -> float:
    # up to the apex of a rebound with e <= 0.8, plus a margin (t = sqrt(2 h / g))
    return math.sqrt(2 * 0.64 * h_mm / 1000 / 9.81) + 0.08


def _bounce_camera(h_mm: float, rng) -> BounceCamera:
    """A narrow camera that sees the release point and the plate at 1.2 mm/px (coarser, and the
    lab's bounce analysis loses the stalk in short rebounds)."""
    mmpp = 1.2
    top = h_mm + 60.0
    plate_row = 30.0 + top / mmpp
    return BounceCamera(width_px=240, height_px=int(plate_row + 40), fps=BOUNCE_FPS, mm_per_px=mmpp,
                        plate_row_px=plate_row, x_center_px=120.0 + rng.uniform(-3, 3),
                        grid_mm=20.0, noise_sigma=0.006, jpeg_quality=80)


def write_hidden_lab(out_dir, hidden: str | HiddenSpec | None, tests=("throw", "bounce"),
                     seed: int = 0, params=None, **kw) -> tuple[pd.DataFrame, HiddenSpec]:
    """Write a lab folder made with the hidden effect; returns ``(truth, spec)``.

    ``hidden`` is ``"EFFECT[:param=value,...]"``, a :class:`HiddenSpec` or None/"none"
    (a folder from the baseline model). ``kw`` go to :func:`hidden_runs` (rpms,
    throws_per_rpm, heights, bounces_per_height, surfaces, spin_z)."""
    spec = hidden if isinstance(hidden, HiddenSpec) else parse_hidden(hidden)
    bad = [t for t in tests if t not in ("throw", "bounce")]
    if bad:
        raise UserError(f"--hidden: tests {bad} are not supported; a hidden-effect lab holds "
                        "throw and/or bounce runs")
    runs, truths = hidden_runs(spec, tuple(tests), seed, params, **kw)
    if not runs:
        raise UserError("--hidden: no trial could be simulated (every run failed)")
    out = Path(out_dir)
    write_lab(out, runs, seed=seed)
    truth = pd.DataFrame([{"run_id": r, **v} for r, v in truths.items()])
    truth.to_csv(out / "truth.csv", index=False, float_format="%.6f")
    return truth, spec


def dem_measurement_lab(hidden: str | HiddenSpec | None = None, seed: int = 0, params=None,
                        tests=("throw",), fps: float = 120.0, mm_per_px: float = 1.6,
                        px_sigma: float = 0.35, e_noise: float = 0.004, e_u: float = 0.0015,
                        **kw):
    """A lab made by the DEM, at the measurement level: ``(table, trajectories, truth)``.

    The trials of :func:`hidden_runs` (throws flown by ``kgsim.experiments.fly``, bounces by
    the DEM bounce test) seen by a camera of ``fps`` and ``mm_per_px`` without rendering: each
    throw's centroid sampled at the frame rate with white pixel noise ``px_sigma`` and measured
    by ``kgvision.measure.throw.measure_throw`` (the distance the vision reports), each
    bounce's e with a measurement error ``e_noise`` (the vision quoting ``e_u``). What
    ``kg diagnose`` sees of a filmed lab, in a second instead of a render; the tables have
    the columns of ``measurements.csv`` and ``trajectories.csv``."""
    from kgvision.measure.throw import measure_throw

    spec = hidden if isinstance(hidden, HiddenSpec) else parse_hidden(hidden)
    runs, truths = hidden_runs(spec, tuple(tests), seed, params, **kw)
    rng = np.random.default_rng([seed, 77])
    outlet = np.array([60.0, 170.0])
    floor_px = outlet[1] + DROP_MM / mm_per_px
    rows, traj = [], []
    for r in runs:
        if isinstance(r, ThrowRun):
            m = r.motion
            tf = np.arange((1.0 + rng.uniform()) / fps, m.t_s[-1], 1.0 / fps)
            x, y = np.interp(tf, m.t_s, m.x_mm), np.interp(tf, m.t_s, m.y_mm)
            px = outlet[0] + x / mm_per_px + px_sigma * rng.standard_normal(len(tf))
            py = outlet[1] - y / mm_per_px + px_sigma * rng.standard_normal(len(tf))
            rec = measure_throw(np.stack([px, py], 1), mm_per_px, tuple(outlet), floor_px,
                                t_s=tf, run_id=r.run_id)
            xm, ym = (px - outlet[0]) * mm_per_px, (outlet[1] - py) * mm_per_px
            keep = ym > -DROP_MM - 25.0
            traj.append(pd.DataFrame({"run_id": r.run_id, "t_s": tf[keep], "x_mm": xm[keep],
                                      "y_mm": ym[keep]}))
            rows.append({"run_id": r.run_id, "test": "throw", "rpm": r.rpm, "fps": fps,
                         "mm_per_px": mm_per_px, "outlet_x_px": outlet[0],
                         "outlet_y_px": outlet[1], "floor_y_px": floor_px,
                         "distance_mm": getattr(rec, "distance_mm", math.nan),
                         "distance_mm_u": getattr(rec, "distance_mm_u", math.nan),
                         "flags": ";".join(getattr(rec, "flags", ()) or ())})
        else:
            tr = truths[r.run_id]
            e = tr["e"] + e_noise * rng.standard_normal()
            rows.append({"run_id": r.run_id, "test": "bounce", "surface": r.surface,
                         "release_height_mm": r.release_height_mm, "H0_mm": tr["H0_mm"],
                         "H1_mm": e * e * tr["H0_mm"], "e": e, "e_u": e_u, "flags": ""})
    table = pd.DataFrame(rows)
    trajectories = (pd.concat(traj, ignore_index=True) if traj else
                    pd.DataFrame(columns=["run_id", "t_s", "x_mm", "y_mm"]))
    truth = pd.DataFrame([{"run_id": k, **v} for k, v in truths.items()])
    return table, trajectories, truth
