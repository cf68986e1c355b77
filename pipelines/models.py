"""Model callables for compare and diagnose: what the DEM predicts for each measured observable.

``LabModel(observed_runs, ...)`` is a callable ``model(base_params, effect, effect_params)``
(the contract of ``pipelines.diagnose``) returning ``test, condition, quantity, predicted,
predicted_u`` for the observables of a lab folder:

* throws: each run's MEASURED launch state (position and velocity at the first frame, from a
  quadratic fit of x(t) and y(t) over the first frames) is replayed in free flight with gravity
  and the body-force effects on (``kgsim.effects`` kernels: drag, air jet, ...). A stalk in
  free flight under forces that do not depend on its orientation moves its centroid as a point
  mass, ``m dv/dt = m g + F(x, v)`` (Newton-Euler: the centroid equation does not couple to the
  rotation), so the replay integrates that equation with the effect kernels themselves (RK4,
  0.5 ms; ``kgsim.experiments.fly`` is the full DEM replay, and a test checks the two agree).
  Observables per run: the trajectory's height above the landing level ``h_at_<X>mm`` and
  the time ``t_at_<X>mm`` at fixed x stations and the landing ``distance_mm`` (the lab's quadratic fit applied to both sides).
* bounces: the DEM impact of the stalk (``kgsim`` Hertz-Mindlin with the restitution and
  normal-force effects on), started just above the surface with the speed of the free fall
  from the release height (the fall and the rise integrated as above with the body forces),
  level, as the hidden-effect labs drop it. Observable: ``e`` at each (surface, release
  height).

The predicted uncertainty of a throw observable propagates the launch state's fit covariance
through the replay (first order, finite differences; GUM, JCGM 100:2008, sec. 5.1.2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numba import njit

from kgvision.errors import UserError

G = 9.81
STATIONS_MM = (200.0, 400.0, 600.0, 800.0, 1000.0, 1200.0)
N_LAUNCH_POINTS = 6
DT_FLIGHT = 5e-4


# ------------------------------------------------------------------ point-mass flight (njit)

@njit(cache=True)
def _no_force(t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0


@njit
def _flight(k1, ep1, k2, ep2, m, x0, z0, vx0, vz0, t0, wy, z_end, dt, nmax, up_only):
    """RK4 of m dv/dt = m g + F1 + F2 in the sim's x-z plane (sim z up); stops below ``z_end``
    (or, with ``up_only``, at the apex). Returns rows (t, x, z, vx, vz)."""
    out = np.empty((nmax, 5))
    x, z, vx, vz, t = x0, z0, vx0, vz0, t0
    n = 0
    for i in range(nmax):
        out[i, 0] = t
        out[i, 1] = x
        out[i, 2] = z
        out[i, 3] = vx
        out[i, 4] = vz
        n = i + 1
        if z < z_end or (up_only and vz <= 0.0):
            break
        ax1, az1 = _acc(k1, ep1, k2, ep2, m, t, x, z, vx, vz, wy)
        ax2, az2 = _acc(k1, ep1, k2, ep2, m, t + 0.5 * dt, x + 0.5 * dt * vx, z + 0.5 * dt * vz,
                        vx + 0.5 * dt * ax1, vz + 0.5 * dt * az1, wy)
        ax3, az3 = _acc(k1, ep1, k2, ep2, m, t + 0.5 * dt, x + 0.5 * dt * (vx + 0.5 * dt * ax1),
                        z + 0.5 * dt * (vz + 0.5 * dt * az1), vx + 0.5 * dt * ax2,
                        vz + 0.5 * dt * az2, wy)
        ax4, az4 = _acc(k1, ep1, k2, ep2, m, t + dt, x + dt * (vx + 0.5 * dt * ax2),
                        z + dt * (vz + 0.5 * dt * az2), vx + dt * ax3, vz + dt * az3, wy)
        x += dt * (vx + dt * (ax1 + ax2 + ax3) / 6.0)
        z += dt * (vz + dt * (az1 + az2 + az3) / 6.0)
        vx += dt * (ax1 + 2.0 * ax2 + 2.0 * ax3 + ax4) / 6.0
        vz += dt * (az1 + 2.0 * az2 + 2.0 * az3 + az4) / 6.0
        t += dt
    return out[:n]


@njit
def _acc(k1, ep1, k2, ep2, m, t, x, z, vx, vz, wy):
    a = k1(*(ep1 + (t, m, x, 0.0, z, vx, 0.0, vz, 0.0, wy, 0.0, 1.0, 0.0, 0.0, 0.0)))
    b = k2(*(ep2 + (t, m, x, 0.0, z, vx, 0.0, vz, 0.0, wy, 0.0, 1.0, 0.0, 0.0, 0.0)))
    return (a[0] + b[0]) / m, (a[2] + b[2]) / m - G


def _body_kernels(effects: list) -> tuple:
    """Up to two active body effects as (kernel, params tuple) pairs, padded with no force."""
    from kgsim.effects import get

    ks = []
    for name, values in effects:
        e = get(name)
        if e.kind == "body" and name != "gravity":
            ks.append((e.kernel, tuple(float(v) for v in e.check_values(values))))
    if len(ks) > 2:
        raise UserError("the flight replay takes at most two body-force effects at once")
    while len(ks) < 2:
        ks.append((_no_force, ()))
    return ks[0][0], ks[0][1], ks[1][0], ks[1][1]


def stalk_mass(template: str = "medium") -> float:
    from kgsim.experiments import Params
    from kgsim.experiments import _engine as E

    mats = E.materials_for(Params()).materials
    t = E.template(template)
    return float(mats[t.material].density * t.mass_per_density)


def flight(effects, x0_mm, y0_mm, vx, vy, t0=0.0, z_end_mm=-400.0, spin_z=0.0,
           dt=DT_FLIGHT, m=None):
    """Lab-frame flight (x right, y up, mm; t s) from a launch state with body effects on.

    Returns an array of rows (t, x_mm, y_mm, vx, vy)."""
    k1, e1, k2, e2 = _body_kernels(effects)
    m = stalk_mass() if m is None else m
    # lab z (toward the camera) is -sim y, so a lab spin about z is -spin about sim y
    r = _flight(k1, e1, k2, e2, m, x0_mm / 1000, y0_mm / 1000, vx, vy, t0, -spin_z,
                z_end_mm / 1000, dt, int(5.0 / dt), False)
    out = r.copy()
    out[:, 1:3] *= 1000.0
    return out


# ------------------------------------------------------------------ throw observables

@dataclass
class ThrowObs:
    run_id: str
    rpm: float
    t0: float
    x0: float
    y0: float
    vx: float
    vy: float
    cov: np.ndarray                      # 4x4 covariance of (x0, y0, vx, vy)
    t_frames: np.ndarray
    drop_mm: float
    stations: tuple
    measured: dict = field(default_factory=dict)     # quantity -> (value, u)


def _local_fit(x, y, at, half=90.0, deg=2):
    sel = np.abs(x - at) <= half
    if sel.sum() < deg + 3 or x[sel].min() > at or x[sel].max() < at:
        return None
    xs, ys = x[sel] - at, y[sel]
    c, cov = np.polyfit(xs, ys, deg, cov=True)
    return float(c[-1]), float(math.sqrt(max(cov[-1, -1], 0.0)))


def throw_observations(traj: pd.DataFrame, table: pd.DataFrame,
                       stations=STATIONS_MM, u_floor_mm: float | None = None) -> list[ThrowObs]:
    """Per measured throw: the launch state and the station observables with uncertainties.

    ``traj`` is ``MeasureResult.trajectories()`` (run_id, t_s, x_mm, y_mm), ``table`` is
    ``MeasureResult.table()`` (rpm, mm_per_px, floor_y_px, outlet_y_px, distance_mm(_u)).
    ``u_floor_mm``: the smallest position uncertainty (default half a pixel: the centroid of a
    blurred silhouette is not better than that however many points a fit uses).
    """
    out = []
    tt = table[table["test"] == "throw"]
    for _, row in tt.iterrows():
        rid = row["run_id"]
        g = traj[(traj["run_id"] == rid)].sort_values("t_s")
        g = g[np.isfinite(g["x_mm"]) & np.isfinite(g["y_mm"])]
        if len(g) < N_LAUNCH_POINTS + 2:
            continue
        t = g["t_s"].to_numpy(float)
        x = g["x_mm"].to_numpy(float)
        y = g["y_mm"].to_numpy(float)
        mmpp = float(row.get("mm_per_px", 1.0) or 1.0)
        floor = 0.5 * mmpp if u_floor_mm is None else u_floor_mm
        drop = (float(row["floor_y_px"]) - float(row["outlet_y_px"])) * mmpp
        # launch state at the first frame: quadratic x(t), y(t) over the first frames
        n = N_LAUNCH_POINTS
        ts = t[:n] - t[0]
        cx, covx = np.polyfit(ts, x[:n], 2, cov=True)
        cy, covy = np.polyfit(ts, y[:n], 2, cov=True)
        sx2 = max(covx[2, 2], (floor / 2) ** 2)
        sy2 = max(covy[2, 2], (floor / 2) ** 2)
        # (x0 mm, y0 mm, vx m/s, vy m/s): the slopes' variances from (mm/s)^2 to (m/s)^2
        cov = np.diag([sx2, sy2, covx[1, 1] / 1e6, covy[1, 1] / 1e6])
        cov[0, 2] = cov[2, 0] = covx[1, 2] / 1e3
        cov[1, 3] = cov[3, 1] = covy[1, 2] / 1e3
        o = ThrowObs(rid, float(row["rpm"]), float(t[0]), float(cx[2]), float(cy[2]),
                     float(cx[1]) / 1000, float(cy[1]) / 1000, cov, t, drop, tuple(stations))
        for X in stations:
            if X <= x[n - 1] + 20:
                continue
            fy = _local_fit(x, y, X)
            ft = _local_fit(x, t, X)
            if fy is None or ft is None:
                continue
            if fy[0] + drop < 20.0:
                continue                 # past the landing level: the stalk has landed there
            o.measured[f"h_at_{X:g}mm"] = (fy[0] + drop, math.hypot(fy[1], floor))
            # time at the station: the x position's uncertainty over the speed there
            vx_here = np.gradient(x, t)[np.argmin(np.abs(x - X))]
            o.measured[f"t_at_{X:g}mm"] = (ft[0], math.hypot(ft[1], floor / max(vx_here, 1.0)))
        d, du = row.get("distance_mm"), row.get("distance_mm_u")
        if d is not None and np.isfinite(d):
            du = float(du) if du is not None and np.isfinite(du) else 0.0
            o.measured["distance_mm"] = (float(d), math.hypot(du, floor))
        out.append(o)
    return out


def _throw_predict(o: ThrowObs, effects: list, m: float, state=None) -> dict:
    x0, y0, vx, vy = (o.x0, o.y0, o.vx, o.vy) if state is None else state
    tr = flight(effects, x0, y0, vx, vy, t0=o.t0, z_end_mm=-o.drop_mm - 60.0, m=m)
    t, x, y = tr[:, 0], tr[:, 1], tr[:, 2]
    pred = {}
    for q in o.measured:
        if q.startswith("h_at_") or q.startswith("t_at_"):
            X = float(q[5:-2])
            if X > x[-1]:
                pred[q] = math.nan
                continue
            pred[q] = float(np.interp(X, x, y + o.drop_mm if q[0] == "h" else t))
        elif q == "distance_mm":
            from kgsim.experiments.throw import distance_from_points
            tf = o.t_frames[(o.t_frames >= t[0]) & (o.t_frames <= t[-1])]
            r = distance_from_points(np.interp(tf, t, x), np.interp(tf, t, y), tf - tf[0],
                                     o.drop_mm)
            pred[q] = float(r.distance_mm) if r else math.nan
    return pred


def _throw_predicted_u(o: ThrowObs, effects: list, m: float) -> dict:
    """First-order propagation of the launch-state covariance (central differences)."""
    base = np.array([o.x0, o.y0, o.vx, o.vy])
    steps = np.sqrt(np.maximum(np.diag(o.cov), 1e-12))
    keys = list(o.measured)
    J = np.zeros((len(keys), 4))
    for j in range(4):
        hi, lo = base.copy(), base.copy()
        hi[j] += steps[j]
        lo[j] -= steps[j]
        ph, pl = _throw_predict(o, effects, m, hi), _throw_predict(o, effects, m, lo)
        J[:, j] = [(ph[k] - pl[k]) / (2 * steps[j]) for k in keys]
    var = np.einsum("ij,jk,ik->i", J, o.cov, J)
    return {k: float(math.sqrt(max(v, 0.0))) for k, v in zip(keys, var)}


def throw_measured_table(obs: list[ThrowObs]) -> pd.DataFrame:
    rows = []
    for o in obs:
        for q, (v, u) in o.measured.items():
            rows.append({"test": "throw", "condition": f"rpm={o.rpm:g};run={o.run_id}",
                         "quantity": q, "mean": v, "std": 0.0, "n": 1, "u": u})
    return pd.DataFrame(rows, columns=["test", "condition", "quantity", "mean", "std", "n", "u"])


# ------------------------------------------------------------------ bounce impact replay

@dataclass(frozen=True)
class BounceCond:
    surface: str
    H0_mm: float


def bounce_e(cond: BounceCond, params, body_effects: list, template: str = "medium",
             dt_fraction: float = 0.05, gap_mm: float = 0.5) -> tuple[float, float]:
    """(e, H1_mm) of a level drop from ``cond.H0_mm`` (lowest point above the surface).

    The fall and the rise are point-mass flights with the body effects; the impact is the DEM
    (Hertz-Mindlin with the contact effects of ``params``), run from ``gap_mm`` above the
    surface until the stalk leaves it and moves up."""
    from kgsim.experiments import _engine as E
    from kgsim.experiments.bounce import quat_axis_angle, quat_rotate

    m = stalk_mass(template)
    H0 = cond.H0_mm / 1000
    fall = _fall_speed(body_effects, H0 - gap_mm / 1000, m)
    tpl = E.template(template)
    contact_params = params.replace(effects=tuple(
        e for e in params.effects if _kind(e if isinstance(e, str) else e[0]) != "body"))
    bench = E.Bench(contact_params, templates=[tpl], dt_fraction=dt_fraction)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    body = quat_rotate(q, tpl.centers)
    lowest = float(np.min(body[:, 2] - tpl.radii))
    if cond.surface == "steel":
        bench.plate(centre=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), half_size=(0.15, 0.15))
        top = 0.0
    elif cond.surface == "stalk":
        rt = E.template("medium")
        bench.add_template(rt)
        D = 2.0 * float(np.max(np.hypot(rt.centers[:, 1], rt.centers[:, 2]) + rt.radii))
        rq = quat_axis_angle((0, 0, 1), math.pi / 2)
        rbody = quat_rotate(rq, rt.centers)
        z_row = -float(np.min(rbody[:, 2] - rt.radii))
        bench.plate(centre=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), half_size=(0.3, 0.15))
        for xr in (np.arange(9) - 4) * D:
            bench.add_clump(rt, (xr, 0.0, z_row), rq, fixed=True)
        top = float(np.max(rbody[:, 2] + rt.radii)) + z_row
    else:
        raise UserError(f"bounce surface {cond.surface!r}: expected steel or stalk")
    z_touch = top - lowest                      # centroid height at first touch
    k = bench.add_clump(tpl, (0.0, 0.0, z_touch + gap_mm / 1000), q, vel=(0.0, 0.0, -fall))
    touched = {"c": False}

    def done(b):
        p = b.position(k)
        v = b.scene.velocities[k]
        if p[2] < z_touch:
            touched["c"] = True
        return touched["c"] and v[2] > 0 and p[2] > z_touch + 1e-4
    bench.run(0.05, every_s=2e-4, callback=done)
    p = bench.position(k)
    v = bench.scene.velocities[k]
    if v[2] <= 0:
        return 0.0, 0.0
    # the apex of the rise (the flight stops when vz <= 0)
    k1, e1, k2, e2 = _body_kernels(body_effects)
    r = _flight(k1, e1, k2, e2, m, 0.0, float(p[2] - z_touch), 0.0, float(v[2]), 0.0, 0.0,
                -1e9, 2e-4, 100000, True)
    H1 = float(r[:, 2].max()) * 1000
    return math.sqrt(max(H1, 0.0) / cond.H0_mm), H1


def _kind(name):
    from kgsim.effects import get
    return get(name).kind


def _fall_speed(body_effects, h_m, m) -> float:
    if not any(_kind(n) == "body" for n, _ in body_effects):
        return math.sqrt(2 * G * h_m)
    k1, e1, k2, e2 = _body_kernels(body_effects)
    r = _flight(k1, e1, k2, e2, m, 0.0, h_m, 0.0, 0.0, 0.0, 0.0, 0.0, 2e-4, 100000, False)
    # last two rows bracket z = 0: interpolate the speed there
    z0, z1 = r[-2, 2], r[-1, 2]
    f = z0 / (z0 - z1) if z0 != z1 else 1.0
    return float(-(r[-2, 4] + f * (r[-1, 4] - r[-2, 4])))


# ------------------------------------------------------------------ the model callable

def _effects_list(params, effect, effect_params) -> list:
    eff = list(params.effect_settings())
    if effect is not None:
        eff = [e for e in eff if e[0] != effect] + [(effect, dict(effect_params))]
    return eff


class LabModel:
    """``model(base_params, effect, effect_params) -> predictions`` for a measured lab folder.

    ``throws``: list of ``ThrowObs``; ``bounce_conditions``: list of ``BounceCond``;
    ``base``: the calibrated ``kgsim.experiments.Params`` (with any effects already on); the
    ``base_params`` dict of a call overrides its numeric fields (e.g. a re-fitted restitution).
    ``fixed_effect_params``: per effect, parameters held fixed when a candidate is switched
    on (e.g. the air jet's outlet geometry).
    """

    def __init__(self, throws=(), bounce_conditions=(), base=None, fixed_effect_params=None):
        from kgsim.experiments import Params

        self.throws = list(throws)
        self.bounce = list(bounce_conditions)
        self.base = base if base is not None else Params()
        self.fixed = dict(fixed_effect_params or {})
        self._m = stalk_mass()
        self._u_cache: dict = {}
        self.calls = 0

    def params_for(self, base_params: dict):
        kw = {k: float(v) for k, v in base_params.items()
              if k in self.base.__dataclass_fields__ and k != "effects"}
        return self.base.replace(**kw)

    def __call__(self, base_params: dict, effect=None, effect_params=None) -> pd.DataFrame:
        self.calls += 1
        p = self.params_for(base_params or {})
        ep = {**self.fixed.get(effect, {}), **(effect_params or {})} if effect else {}
        effects = _effects_list(p, effect, ep)
        rows = []
        speed = float((base_params or {}).get("launch_speed_factor", 1.0))
        for o in self.throws:
            state = (o.x0, o.y0, o.vx * speed, o.vy * speed)
            pred = _throw_predict(o, effects, self._m, state)
            key = (o.run_id, tuple(o.measured))
            if key not in self._u_cache:
                self._u_cache[key] = _throw_predicted_u(o, effects, self._m)
            pu = self._u_cache[key]
            for q, v in pred.items():
                rows.append({"test": "throw", "condition": f"rpm={o.rpm:g};run={o.run_id}",
                             "quantity": q, "predicted": v, "predicted_u": pu.get(q, 0.0)})
        if self.bounce:
            pc = p.replace(effects=tuple((n, tuple(sorted(v.items()))) if v else n
                                         for n, v in effects))
            for c in self.bounce:
                e, H1 = bounce_e(c, pc, effects)
                cond = f"surface={c.surface};release_height_mm={c.H0_mm:g}"
                rows.append({"test": "bounce", "condition": cond, "quantity": "e",
                             "predicted": e, "predicted_u": 0.0})
        return pd.DataFrame(rows, columns=["test", "condition", "quantity", "predicted",
                                           "predicted_u"])


# Floor of a run's e uncertainty: the lab's e (free-flight parabolas before and after the
# impact, intersected) and the DEM's first-touch e differ by up to 0.003 on the same motion of a
# level stalk (kgsim.experiments.bounce.lab_analysis at 100-700 mm), and the vision's e on
# synthetic media of known truth is off by about as much again; the per-run e_u the vision
# quotes (the fit's own scatter) is often ten times smaller.
E_U_FLOOR = 0.004


def bounce_measured_table(table: pd.DataFrame) -> tuple[pd.DataFrame, list[BounceCond]]:
    """Bounce observables (e per surface and release height) and their conditions."""
    from pipelines.compare import observables_from_measurements

    b = table[table["test"] == "bounce"]
    if b.empty:
        return pd.DataFrame(columns=["test", "condition", "quantity", "mean", "std", "n", "u"]), []
    b = b.copy()
    eu = pd.to_numeric(b.get("e_u", pd.Series(np.nan, index=b.index)), errors="coerce")
    b["e_u"] = np.sqrt(eu.fillna(0.0) ** 2 + E_U_FLOOR ** 2)
    obs = observables_from_measurements(b)
    obs = obs[obs["quantity"] == "e"].reset_index(drop=True)
    conds = []
    ok = pd.to_numeric(b["e"], errors="coerce").notna()
    for _, r in b[ok].drop_duplicates(["surface", "release_height_mm"]).iterrows():
        conds.append(BounceCond(str(r["surface"]), float(r["release_height_mm"])))
    return obs, conds


def lab_model(result, base=None, stations=STATIONS_MM, fixed_effect_params=None):
    """(observed table, LabModel) for a ``kgvision.lab.MeasureResult``-like object with
    ``table()`` and ``trajectories()`` (or a ``(table, trajectories)`` pair)."""
    if isinstance(result, tuple):
        table, traj = result
    else:
        table, traj = result.table(), result.trajectories()
    throws = throw_observations(traj, table, stations) if (table["test"] == "throw").any() else []
    bobs, bconds = bounce_measured_table(table)
    parts = [d for d in (throw_measured_table(throws), bobs) if not d.empty]
    observed = (pd.concat(parts, ignore_index=True) if parts else bobs)
    for c in ("mean", "std", "u"):
        observed[c] = pd.to_numeric(observed[c], errors="coerce").astype(float)
    model = LabModel(throws, bconds, base, fixed_effect_params)
    return observed, model


# ------------------------------------------------------------------ inputs at the edges

def load_calibration(path):
    """``calibration.json`` -> ``(Params, effects {name: {param: value}}, values {name: value})``.

    Accepted: ``{"parameters": {name: {"value": x, "uncertainty": u}}, "effects": {name:
    {param: value}}}`` (``"values"`` for ``"parameters"``, plain numbers for the objects) or a
    flat ``{name: value}``. Effects are checked against ``kgsim.effects`` (load user effects
    first). Every problem is a ``UserError`` naming the file and the key."""
    import json
    from pathlib import Path

    from kgsim.effects import get
    from kgsim.experiments import Params

    p = Path(path)
    try:
        d = json.loads(p.read_text())
    except FileNotFoundError:
        raise UserError(f"{p}: calibration file not found") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}): "
                        f"{exc.msg}") from None
    if not isinstance(d, dict):
        raise UserError(f"{p}: expected a JSON object with 'parameters' (and optionally "
                        "'effects'), or a flat {name: value} object")
    effects = d.get("effects") or {}
    if isinstance(effects, list):
        effects = {e: {} for e in effects}
    if not isinstance(effects, dict):
        raise UserError(f"{p}: 'effects': expected an object {{effect: {{param: value}}}}")
    pars = d.get("parameters", d.get("values"))
    if pars is None:
        pars = {k: v for k, v in d.items() if k != "effects"}
    if not isinstance(pars, dict):
        raise UserError(f"{p}: 'parameters': expected an object {{name: {{\"value\": x}}}}")
    values = {}
    for k, v in pars.items():
        if isinstance(v, dict):
            if "value" not in v:
                raise UserError(f"{p}: parameters.{k}: expected a 'value' key, got "
                                f"{sorted(v)}")
            v = v["value"]
        values[k] = v
    base = Params.from_dict(values, source=str(p))
    eff = {}
    for name, kv in effects.items():
        if kv is None:
            kv = {}
        if not isinstance(kv, dict):
            raise UserError(f"{p}: effects.{name}: expected an object {{param: value}}, got "
                            f"{kv!r}")
        try:
            get(name).check_values(kv)
        except UserError as exc:
            raise UserError(f"{p}: effects.{name}: {exc}") from None
        eff[name] = {k: float(v) for k, v in kv.items()}
    base = base.replace(effects=tuple(base.effects) + tuple(eff.items()))
    return base, eff, {k: getattr(base, k) for k in values if isinstance(getattr(base, k), float)}


def measure_or_reuse(lab, out, progress: bool = True):
    """(measurements table, trajectories) of a lab folder: ``OUT/measurements.csv`` and
    ``OUT/trajectories.csv`` when they were written from the same ``runs.csv`` (hash in
    ``OUT/measured_from.json``), else ``kgvision.lab.measure_lab`` and those files written."""
    import hashlib
    import json
    from pathlib import Path

    lab, out = Path(lab), Path(out)
    runs = lab / "runs.csv"
    if not runs.is_file():
        raise UserError(f"{lab}: not a lab folder (no runs.csv)")
    hs = hashlib.sha1(runs.read_bytes())
    for f in sorted(lab.rglob("*")):                  # media changed under the same runs.csv
        if f.is_file():
            st = f.stat()
            hs.update(f"{f.relative_to(lab)}:{st.st_size}:{st.st_mtime_ns}".encode())
    h = hs.hexdigest()
    stamp = out / "measured_from.json"
    mcsv, tcsv = out / "measurements.csv", out / "trajectories.csv"
    if stamp.exists() and mcsv.exists() and tcsv.exists():
        try:
            if json.loads(stamp.read_text()).get("runs_sha1") == h:
                return (pd.read_csv(mcsv, keep_default_na=True), pd.read_csv(tcsv))
        except (ValueError, OSError):
            pass
    from kgvision.lab import measure_lab

    res = measure_lab(lab, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    table, traj = res.table(), res.trajectories()
    table.to_csv(mcsv, index=False)
    traj.to_csv(tcsv, index=False)
    stamp.write_text(json.dumps({"lab": str(lab.resolve()), "runs_sha1": h}))
    return table, traj
