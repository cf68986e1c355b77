"""Held-out lab data drawn by a renderer independent of the effect library.

What ``kg diagnose`` is checked against must not be made by the formulas it fits: this module
has its own physics, its own integrator and its own noise model, and shares nothing with
``kgsim.effects`` or ``kgvision.synth``. It returns what the vision hands the diagnosis (the
measurements table and the trajectories, ``pipelines.models.measure_or_reuse``'s pair), so a
held-out folder costs milliseconds instead of a render and a measurement: a stand-in at the
measurement level, with the errors a filmed lab shows.

Physics (lab frame: x right, y up, origin at the outlet; SI inside):

* drag: F = -1/2 rho_a C_d A |v_r| v_r with the Reynolds-dependent C_d of Ganser (1993,
  Powder Technol. 77, 143, eq. 18) for a non-spherical particle of sphericity phi
  (Stokes shape factor K1 and Newton shape factor K2 of his eqs. 8 and 9), times ``k_shape``
  (a tumbling stalk's extra loss); A = pi d_v^2 / 4 of the volume-equivalent sphere.
* jet: an outlet flow along +x, exponential in distance and Gaussian in the distance r from
  its axis, u = U0 exp(-s / L) exp(-r^2 / (2 w^2)), the particle dragged relative to it with
  the law above (a profile unlike the library's plane jet).
* restitution: Thornton's elastic-perfectly-plastic impact (Thornton 1997, J. Appl. Mech. 64,
  383, eq. 43), e(v) for impact speeds above the yield speed v_y, scaled to ``e0`` at 2.62 m/s.
* lift: Magnus lift F_L = 1/2 rho_a C_L A |v|^2 along omega x v / |omega x v|, with the
  spin-ratio law of Sawicki, Hubbard & Stronge (2003, Am. J. Phys. 71, 1152, eq. 6):
  C_L = 1.5 S (S < 0.1), 0.09 + 0.6 S (S >= 0.1), S = r omega / v, times ``gain``.

Noise (what a filmed lab shows and the pixel error alone does not): per point white centroid
noise and a tumbling wobble of the silhouette's centroid (twice the spin frequency), per
folder a scale error and a misplaced outlet and floor line, per throw a random first-frame
phase; per bounce a trial-to-trial scatter of e (tilt, spot to spot) far above the e_u the
vision quotes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

G = 9.81
RHO_AIR = 1.205
MU_AIR = 1.81e-5
# the renderer's own stalk: a cylinder D = 18 mm, L = 24 mm
D_STALK = 0.018
L_STALK = 0.024
VOLUME = math.pi / 4 * D_STALK ** 2 * L_STALK
D_V = (6 * VOLUME / math.pi) ** (1 / 3)
AREA = math.pi / 4 * D_V ** 2
PHI = 0.868                    # sphericity of that cylinder
V_REF = 2.62                   # 350 mm free fall
STATIONS_MM = (200.0, 400.0, 600.0, 800.0, 1000.0, 1200.0)
N_LAUNCH_FRAMES = 6            # the frames the lab's launch fit uses (pipelines.models.N_LAUNCH_POINTS)


@dataclass(frozen=True)
class SetUp:
    """A camera and bench set-up (what varies between labs)."""

    fps: float = 120.0
    mm_per_px: float = 1.6
    drop_mm: float = 300.0
    eta: float = 0.5           # launch speed / rim speed
    plate_radius_m: float = 0.1
    angle_deg: float = 14.0
    spin_rad_s: float = 50.0
    rho_p: float = 600.0       # dry stalk density, kg/m^3
    px_sigma: float = 0.35     # white centroid noise, px
    wobble_px: float = 0.25    # tumbling wobble of the centroid, px
    scale_err: float = 0.001   # relative sd of the folder's scale error
    line_err_px: float = 0.3   # sd of the outlet and floor lines' placement, px
    rpms: tuple = (400, 500, 600, 700)
    throws_per_rpm: int = 2
    heights: tuple = (150, 250, 350, 450, 550)
    bounces_per_height: int = 2
    e_scatter: float = 0.012   # relative trial-to-trial scatter of e
    e_noise: float = 0.003     # measurement error of one e
    e_u_quoted: float = 0.0015


SETUPS = {
    "a": SetUp(),
    "b": SetUp(fps=240.0, mm_per_px=1.2, drop_mm=250.0, eta=0.52, angle_deg=16.0,
               spin_rad_s=40.0, rho_p=550.0, px_sigma=0.45, wobble_px=0.3, rpms=(400, 475, 550,
                                                                             625, 700)),
    "c": SetUp(fps=150.0, mm_per_px=2.0, drop_mm=350.0, eta=0.47, angle_deg=12.0,
               spin_rad_s=60.0, rho_p=650.0, px_sigma=0.3, wobble_px=0.2, throws_per_rpm=3,
               heights=(150, 230, 310, 390, 470, 550), bounces_per_height=2),
}


@dataclass
class Hidden:
    effect: str | None                     # drag, jet, restitution, lift or None
    values: dict = field(default_factory=dict)


DEFAULTS = {
    "drag": {"k_shape": 2.0},
    "jet": {"U0": 12.0, "L": 0.3, "w": 0.06, "k_shape": 1.0},
    "restitution": {"v_y": 0.05, "e0": 0.62},
    "lift": {"gain": 3.0},
    None: {},
}


def ganser_cd(re: float, phi: float = PHI) -> float:
    """Ganser (1993) eq. 18 with the isometric shape factors of his eqs. 8 and 9."""
    if re <= 0:
        return 0.0
    k1 = 1.0 / (1.0 / 3.0 + 2.0 / 3.0 * phi ** -0.5)
    k2 = 10 ** (1.8148 * (-math.log10(phi)) ** 0.5743)
    rk = re * k1 * k2
    return k2 * (24.0 / rk * (1 + 0.1118 * rk ** 0.6567) + 0.4305 / (1 + 3305.0 / rk))


def thornton_e(v: float, v_y: float) -> float:
    """Thornton (1997) eq. 43: restitution of an elastic-perfectly-plastic impact."""
    if v <= v_y:
        return 1.0
    q = v_y / v
    return (math.sqrt(6 * math.sqrt(3) / 5) * math.sqrt(1 - q * q / 6) *
            (q / (q + 2 * math.sqrt(6 / 5 - q * q / 5))) ** 0.25)


def _accel(h: Hidden, su: SetUp, x, y, vx, vy, wz):
    """Acceleration of the stalk's centroid (m/s^2) under gravity and the hidden effect."""
    ax, ay = 0.0, -G
    m = su.rho_p * VOLUME
    e, p = h.effect, h.values
    if e in ("drag", "jet"):
        ux = 0.0
        if e == "jet" and x > 0:
            ux = p["U0"] * math.exp(-x / p["L"]) * math.exp(-y * y / (2 * p["w"] ** 2))
        rx, ry = vx - ux, vy
        s = math.hypot(rx, ry)
        cd = p.get("k_shape", 1.0) * ganser_cd(RHO_AIR * s * D_V / MU_AIR)
        k = -0.5 * RHO_AIR * cd * AREA * s / m
        ax += k * rx
        ay += k * ry
    elif e == "lift":
        s = math.hypot(vx, vy)
        if s > 0:
            spin = D_STALK / 2 * abs(wz) / s
            cl = p.get("gain", 1.0) * (1.5 * spin if spin < 0.1 else 0.09 + 0.6 * spin)
            f = 0.5 * RHO_AIR * cl * AREA * s * s / m
            sg = 1.0 if wz > 0 else -1.0          # omega (along z) x v, normalized
            ax += f * (-vy / s) * sg
            ay += f * (vx / s) * sg
    return ax, ay


def _fly(h, su, vx, vy, wz, y_end, dt=1e-3):
    """RK4 (Hairer, Norsett & Wanner, sec. II.1) from the outlet to ``y_end`` (m)."""
    t, s = 0.0, np.array([0.0, 0.0, vx, vy])
    out = [(t, *s)]

    def f(s):
        ax, ay = _accel(h, su, s[0], s[1], s[2], s[3], wz)
        return np.array([s[2], s[3], ax, ay])
    while s[1] > y_end and t < 3.0:
        k1 = f(s)
        k2 = f(s + 0.5 * dt * k1)
        k3 = f(s + 0.5 * dt * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
        out.append((t, *s))
    return np.array(out)


def _noise_free(tr, tf, out_true, s_true, outlet, floor_px, su) -> dict:
    """A throw's noise-free observables in the lab's frame (``nf_`` + the quantity): the
    heights and times at the stations on the true track seen through the lab's lines and
    scale, the distance by ``kgvision.measure.throw.measure_throw`` on the noise-free
    centroids of the filmed frames."""
    from kgvision.measure.throw import measure_throw

    # the camera's pixels of the dense track, then the lab's mm (as heldout_lab maps them)
    xl = (out_true[0] + tr[:, 1] * 1000 / s_true - outlet[0]) * su.mm_per_px
    yl = (outlet[1] - out_true[1] + tr[:, 2] * 1000 / s_true) * su.mm_per_px
    drop = (floor_px - outlet[1]) * su.mm_per_px
    out = {}
    for X in STATIONS_MM:
        if X < xl[-1]:
            out[f"nf_h_at_{X:g}mm"] = float(np.interp(X, xl, yl) + drop)
            out[f"nf_t_at_{X:g}mm"] = float(np.interp(X, xl, tr[:, 0]))
    px = out_true[0] + np.interp(tf, tr[:, 0], tr[:, 1]) * 1000 / s_true
    py = out_true[1] - np.interp(tf, tr[:, 0], tr[:, 2]) * 1000 / s_true
    rec = measure_throw(np.stack([px, py], 1), su.mm_per_px, tuple(outlet), floor_px, t_s=tf)
    out["nf_distance_mm"] = float(getattr(rec, "distance_mm", math.nan))
    # the true state at the first filmed frame in the lab's frame (mm, m/s), from which a
    # model replayed without the launch fit's error is judged
    k = 1000 / s_true * su.mm_per_px
    out.update(nf_t0_s=float(tf[0]),
               nf_x0_mm=(out_true[0] - outlet[0]) * su.mm_per_px
               + float(np.interp(tf[0], tr[:, 0], tr[:, 1])) * k,
               nf_y0_mm=(outlet[1] - out_true[1]) * su.mm_per_px
               + float(np.interp(tf[0], tr[:, 0], tr[:, 2])) * k,
               nf_vx=float(np.interp(tf[0], tr[:, 0], tr[:, 3])) * k / 1000,
               nf_vy=float(np.interp(tf[0], tr[:, 0], tr[:, 4])) * k / 1000)
    # the noise-free centroids of the launch frames the lab reads a launch state from
    # (pipelines.models.N_LAUNCH_POINTS of them), in the lab's frame (mm): the launch state a
    # model itself would read from them is what own_launch_error replays from
    for j in range(min(N_LAUNCH_FRAMES, len(tf))):
        out[f"nf_lt{j}"] = float(tf[j])
        out[f"nf_lx{j}"] = (out_true[0] - outlet[0]) * su.mm_per_px + \
            float(np.interp(tf[j], tr[:, 0], tr[:, 1])) * k
        out[f"nf_ly{j}"] = (outlet[1] - out_true[1]) * su.mm_per_px + \
            float(np.interp(tf[j], tr[:, 0], tr[:, 2])) * k
    return out


def heldout_lab(hidden: Hidden | str | None, setup: str | SetUp = "a", seed: int = 0,
                tests=("throw",)):
    """``(table, trajectories, truth)`` of a held-out lab with ``hidden`` physics.

    ``hidden``: a :class:`Hidden`, or one of drag, jet, restitution, lift, None (default
    values of :data:`DEFAULTS`). ``table`` and ``trajectories`` have the columns the vision
    writes (``measurements.csv``, ``trajectories.csv``)."""
    from kgvision.measure.throw import measure_throw

    if not isinstance(hidden, Hidden):
        hidden = Hidden(hidden, dict(DEFAULTS[hidden]))
    su = SETUPS[setup] if isinstance(setup, str) else setup
    rng = np.random.default_rng([seed, 14])
    rows, traj, truth = [], [], []
    if "throw" in tests:
        s_true = su.mm_per_px * (1 + su.scale_err * rng.standard_normal())
        outlet = np.array([60.0, 170.0])
        floor_px = outlet[1] + su.drop_mm / su.mm_per_px
        # where the lines really are: the lab marks them to a fraction of a pixel
        out_true = outlet + su.line_err_px * rng.standard_normal(2)
        floor_true = floor_px + su.line_err_px * rng.standard_normal()
        drop_true = (floor_true - out_true[1]) * s_true / 1000
        for rpm in su.rpms:
            for j in range(su.throws_per_rpm):
                rid = f"throw_{rpm:g}_{j + 1}"
                v = su.eta * 2 * math.pi * rpm / 60 * su.plate_radius_m * \
                    (1 + 0.03 * rng.standard_normal())
                a = math.radians(su.angle_deg + 2.0 * rng.standard_normal())
                wz = su.spin_rad_s * (1 + 0.15 * rng.standard_normal())
                tr = _fly(hidden, su, v * math.cos(a), v * math.sin(a), wz, -drop_true - 0.03)
                t0 = (1.0 + rng.uniform()) / su.fps
                tf = np.arange(t0, tr[-1, 0], 1.0 / su.fps)
                x = np.interp(tf, tr[:, 0], tr[:, 1])
                y = np.interp(tf, tr[:, 0], tr[:, 2])
                th = rng.uniform(0, 2 * math.pi) + wz * tf
                # pixels where the camera sees the centroid: true position, wobble, noise
                px = out_true[0] + x * 1000 / s_true + su.wobble_px * np.cos(2 * th) + \
                    su.px_sigma * rng.standard_normal(len(tf))
                py = out_true[1] - y * 1000 / s_true + su.wobble_px * np.sin(2 * th) + \
                    su.px_sigma * rng.standard_normal(len(tf))
                rec = measure_throw(np.stack([px, py], 1), su.mm_per_px, tuple(outlet),
                                    floor_px, t_s=tf, run_id=rid)
                xm = (px - outlet[0]) * su.mm_per_px
                ym = (outlet[1] - py) * su.mm_per_px
                keep = ym > -su.drop_mm - 25.0
                traj.append(pd.DataFrame({"run_id": rid, "t_s": tf[keep], "x_mm": xm[keep],
                                          "y_mm": ym[keep]}))
                rows.append({"run_id": rid, "test": "throw", "rpm": float(rpm), "fps": su.fps,
                             "mm_per_px": su.mm_per_px, "outlet_x_px": outlet[0],
                             "outlet_y_px": outlet[1], "floor_y_px": floor_px,
                             "distance_mm": getattr(rec, "distance_mm", math.nan),
                             "distance_mm_u": getattr(rec, "distance_mm_u", math.nan),
                             "flags": ";".join(getattr(rec, "flags", ()) or ())})
                xt = np.interp(-drop_true, tr[::-1, 2], tr[::-1, 1]) * 1000
                row = {"run_id": rid, "distance_mm": xt, "launch_speed_mps": v,
                       "launch_angle_deg": math.degrees(a)}
                # the true height above the landing level and time at the stations
                for X in STATIONS_MM:
                    if X < tr[-1, 1] * 1000:
                        row[f"h_at_{X:g}mm"] = (np.interp(X / 1000, tr[:, 1], tr[:, 2])
                                                + drop_true) * 1000
                        row[f"t_at_{X:g}mm"] = float(np.interp(X / 1000, tr[:, 1], tr[:, 0]))
                # the noise-free observables (nf_*): what the lab's own procedure reads from
                # the track without centroid noise and wobble, in its frame (the lines and
                # scale as it marked them) -- the measured value minus its noise, the target
                # a model's prediction is judged against (the folder's line and scale errors
                # are a measurement error no model removes, and the distance is the lab's
                # quadratic's crossing, not the flight's)
                row.update(_noise_free(tr, tf, out_true, s_true, outlet, floor_px, su))
                truth.append(row)
    if "bounce" in tests:
        e0 = hidden.values.get("e0", 0.62)
        ethr = (lambda vv: thornton_e(vv, hidden.values["v_y"]) /
                thornton_e(V_REF, hidden.values["v_y"])) \
            if hidden.effect == "restitution" else (lambda vv: 1.0)
        for h in su.heights:
            vimp = math.sqrt(2 * G * h / 1000)
            for k in range(su.bounces_per_height):
                rid = f"bounce_steel_{h:g}_{k + 1}"
                e_true = min(e0 * ethr(vimp), 0.95)
                e_trial = e_true * (1 + su.e_scatter * rng.standard_normal())
                e_m = e_trial + su.e_noise * rng.standard_normal()
                H0 = h + 0.5 * rng.standard_normal()
                rows.append({"run_id": rid, "test": "bounce", "surface": "steel",
                             "release_height_mm": float(h), "H0_mm": H0,
                             "H1_mm": e_m * e_m * H0, "e": e_m, "e_u": su.e_u_quoted,
                             "flags": ""})
                truth.append({"run_id": rid, "e": e_true})
    table = pd.DataFrame(rows)
    trajectories = (pd.concat(traj, ignore_index=True) if traj else
                    pd.DataFrame(columns=["run_id", "t_s", "x_mm", "y_mm"]))
    return table, trajectories, pd.DataFrame(truth)


# ------------------------------------------------------------ judging a model by the truth

def truth_error(adjusted, keys, truth, prefix: str = "nf_") -> float:
    """RMS relative model error over ``keys`` against the renderer's noise-free truth:
    (prediction, each throw at the launch state its data call for) - (true observable), over
    the true observable. ``prefix`` "nf_": the noise-free observable in the lab's frame
    (``pipelines.heldout``: what the lab's procedure reads from the track without centroid
    noise, through its lines and scale as marked); "": the physical truth (the folder's line
    and scale errors and the distance's lack of fit then count as model error). The measured
    value's own noise is not in either (no model can remove it); the launch state's estimate
    from the data still is."""
    if adjusted is None or keys is None or truth is None or truth.empty:
        return float("nan")
    sel = adjusted.merge(keys, on=["test", "condition", "quantity"])
    tr = truth.set_index("run_id")
    # a bounce's condition is its surface and release height (the repeats' mean e): the true
    # e of that height (the renderer's e before its trial-to-trial scatter)
    e_at = {}
    if "e" in tr.columns:
        for r, e in tr["e"].dropna().items():
            parts = str(r).split("_")
            e_at[(parts[1], float(parts[2]))] = float(e)

    def true_value(cond, q):
        kv = dict(p.split("=", 1) for p in cond.split(";") if "=" in p)
        if "run" in kv:
            r, q = kv["run"], prefix + q
            return tr.at[r, q] if q in tr.columns and r in tr.index else np.nan
        if q == "e" and "release_height_mm" in kv:
            return e_at.get((kv.get("surface"), float(kv["release_height_mm"])), np.nan)
        return np.nan
    tv = np.array([true_value(c, q) for c, q in zip(sel["condition"], sel["quantity"])], float)
    rel = (sel["predicted"].to_numpy(float) - tv) / tv
    rel = rel[np.isfinite(rel)]
    return float(np.sqrt(np.mean(rel ** 2))) if len(rel) else float("nan")


def true_launch_error(model, keys, truth, effect=None, effect_params=None,
                      base_params=None) -> float:
    """RMS relative model error over ``keys`` with each throw replayed from its TRUE launch
    state (the renderer's, in the lab's frame) against the noise-free observables: the error
    of the model itself, with neither the measurement's noise nor the launch fit's (which
    takes up part of the noise) in it. ``effect``: the candidate switched on with its fitted
    ``effect_params`` (None: the baseline), ``base_params`` the re-fitted baseline's."""
    from pipelines.models import _throw_predict

    if keys is None or truth is None or "nf_x0_mm" not in truth or not model.throws:
        return float("nan")
    effects, rows = _replays(model, keys, truth, effect, effect_params, base_params)
    rel = []
    for o, row, qs in rows:
        state = (row["nf_x0_mm"], row["nf_y0_mm"], row["nf_vx"], row["nf_vy"])
        _score(_throw_predict(o, effects, model._m, state), row, qs, rel)
    return float(np.sqrt(np.mean(np.square(rel)))) if rel else float("nan")


def _replays(model, keys, truth, effect, effect_params, base_params):
    """The effects of the model to replay (the candidate on with ``effect_params``, or the
    baseline) and, per throw that ``keys`` names and the truth holds from the same first
    frame, (throw, its truth row, its quantities)."""
    from pipelines.models import _effects_list

    tr = truth.set_index("run_id")
    want = {}
    for c, q in zip(keys["condition"], keys["quantity"]):
        if "run=" in c:
            want.setdefault(c.split("run=")[1], []).append(q)
    p = model.params_for(base_params or {})
    ep = {**model.fixed.get(effect, {}), **(effect_params or {})} if effect else {}
    effects = _effects_list(p, effect, ep)
    rows = []
    for o in model.throws:
        if o.run_id not in want or o.run_id not in tr.index:
            continue
        row = tr.loc[o.run_id]
        if abs(row["nf_t0_s"] - o.t0) > 1e-9:
            continue                    # a replay from another frame: not comparable
        rows.append((o, row, want[o.run_id]))
    return effects, rows


def _score(pred, row, quantities, rel) -> None:
    """Append each quantity's relative error against the noise-free truth (``nf_`` + q)."""
    for q in quantities:
        tv = row.get("nf_" + q, np.nan)
        if q in pred and np.isfinite(pred[q]) and np.isfinite(tv):
            rel.append((pred[q] - tv) / tv)


def own_launch_error(model, keys, truth, effect=None, effect_params=None,
                     base_params=None) -> float:
    """RMS relative model error over ``keys`` with each throw replayed from the launch state
    the model itself reads from the noise-free launch frames, against the noise-free
    observables.

    :func:`true_launch_error` replays from the renderer's state at the first filmed frame.
    Where a flow acts within the launch frames that state is not what the data can tell: the
    frames fix the track, and a model whose push over them differs (a narrower, faster jet)
    fits them from another state at the first frame; the split between the state and the
    push is then unidentified, and the true state charges the model for it. Here each
    throw's state (x0, y0, vx, vy at the first frame) is the least-squares fit of the model's
    own replay (the candidate on) to the renderer's noise-free centroids of the launch frames
    (``nf_lt*``, ``nf_lx*``, ``nf_ly*``: the frames the lab's launch fit uses, without their
    noise); the observables beyond them are then predicted and compared. No noise is in it,
    and the stations and the distance do not enter the launch state."""
    from scipy import optimize

    from pipelines.models import _throw_predict, flight

    if keys is None or truth is None or "nf_lx0" not in truth or not model.throws:
        return float("nan")
    effects, rows = _replays(model, keys, truth, effect, effect_params, base_params)
    rel = []
    for o, row, qs in rows:
        js = [j for j in range(N_LAUNCH_FRAMES) if f"nf_lx{j}" in row and
              np.isfinite(row[f"nf_lx{j}"])]
        tl = np.array([row[f"nf_lt{j}"] for j in js], float)
        xl = np.array([row[f"nf_lx{j}"] for j in js], float)
        yl = np.array([row[f"nf_ly{j}"] for j in js], float)

        def res(th):
            f = flight(effects, th[0], th[1], th[2], th[3], t0=o.t0,
                       z_end_mm=-o.drop_mm - 300.0, m=model._m)
            return np.concatenate([np.interp(tl, f[:, 0], f[:, 1]) - xl,
                                   np.interp(tl, f[:, 0], f[:, 2]) - yl])
        th0 = np.array([row["nf_x0_mm"], row["nf_y0_mm"], row["nf_vx"], row["nf_vy"]], float)
        # mm and m/s: a velocity step of 1e-3 m/s against a position step of 1e-3 mm
        fit = optimize.least_squares(res, th0, x_scale=np.array([1.0, 1.0, 0.01, 0.01]),
                                     diff_step=1e-6, xtol=1e-10, ftol=1e-12, max_nfev=60)
        _score(_throw_predict(o, effects, model._m, tuple(fit.x)), row, qs, rel)
    return float(np.sqrt(np.mean(np.square(rel)))) if rel else float("nan")
