"""An example output folder for the report: fake but plausible lab, compare and diagnosis
artifacts, and the calibration sections from the paper's own numbers.

Used by the report's tests and for the screenshot in the README; it tests the report, not the
science. The lab values scatter around the paper's bench means; the "truth" of the synthetic lab
and the diagnosis are invented for the example (the provenance says so). The calibration steps
are the paper's: sweeps of Tables 2 to 4 with Eqs. 2, 4 and 5, the steepest-ascent path
(Table 5), the CCD of Table 7 with the ANOVA of Table 8 and the optimum, Table 9's throws.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from pipelines.paper import CALIBRATED, tables

G = 9.81  # m/s^2


def write_example_out(out_dir, *, seed: int = 0, truth: bool = True,
                      parts=("lab", "calibration", "verification", "compare", "diagnose",
                             "provenance")) -> Path:
    """Write an example output folder to ``out_dir`` and return its path.

    ``parts`` chooses which producers' artifacts to write, so that tests can leave some out.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    p = tables()
    meas = _measurements(p, rng)
    if "lab" in parts:
        meas.to_csv(out / "measurements.csv", index=False)
        _summary(meas).to_csv(out / "summary.csv", index=False)
        pd.DataFrame({"run_id": ["throw_700_r3"],
                      "message": ["trajectory lost after 4 frames: stalk left the field of "
                                  "view"]}).to_csv(out / "failures.csv", index=False)
        _overlays(out / "overlays", meas, rng)
    if "calibration" in parts:
        _calibration(out, p, meas)
        if truth:
            t = {k: round(v * f, 4) for (k, v), f in zip(
                CALIBRATED.items(), (1.01, 0.985, 1.02, 0.94, 1.18, 0.9))}
            (out / "truth_params.json").write_text(json.dumps(
                {"parameters": t, "note": "example: invented truth of a synthetic lab"}, indent=1))
    if "verification" in parts:
        _verification(out, p)
    traj = _trajectories(p, meas, rng, sim="verification" in parts)
    if "lab" in parts or "verification" in parts:
        traj.to_csv(out / "trajectories.csv", index=False)
    if "compare" in parts:
        _compare(out, meas, rng)
    if "diagnose" in parts:
        _diagnose(out)
    if "provenance" in parts:
        hashes = {f.name: hashlib.sha256(f.read_bytes()).hexdigest()[:16]
                  for f in sorted(out.glob("*.csv"))}
        (out / "provenance.json").write_text(json.dumps({
            "suite_version": "kgcal 0.1.0", "command": "pipelines.report.example",
            "note": "example folder: lab values, truth and diagnosis are invented; the "
                    "calibration steps are the paper's numbers",
            "lab_folder": "sample_media/", "input_hashes_sha256": hashes,
            "seeds": {"example": seed, "dem_repeats": [11, 12, 13]},
            "run_times_s": {"measure": 41.2, "calibrate": 312.5, "compare": 58.1,
                            "diagnose": 140.9}}, indent=1))
    return out


# ---------------------------------------------------------------- lab
def _measurements(p, rng) -> pd.DataFrame:
    rows = []
    for surf, key in (("steel", "bounce_stalk_steel"), ("stalk", "bounce_stalk_stalk")):
        b = p[key]
        for h, h1 in zip(b["bench_release_mm"], b["bench_bounce_mm"]):
            for r in range(1, 4):
                H0 = h * (1 + rng.normal(0, 0.01))
                H1 = h1 * (1 + rng.normal(0, 0.03))
                rows.append({"run_id": f"bounce_{surf}_{h}_r{r}", "test": "bounce",
                             "source": "lab", "surface": surf, "release_height_mm": h,
                             "H0_mm": H0, "H0_mm_u": 1.2, "H1_mm": H1, "H1_mm_u": 1.0,
                             "e": math.sqrt(H1 / H0),
                             "e_u": 0.5 * math.sqrt(H1 / H0) * math.hypot(1 / H1, 1.2 / H0),
                             "flags": ""})
    rows[4]["flags"] = "rotated_at_impact"
    s = p["slope_test"]
    for o in ("transverse", "longitudinal", "oblique"):
        for r in range(1, 4):
            a = s["bench_angle_deg"][o] + rng.normal(0, 0.15)
            rows.append({"run_id": f"slope_{o}_r{r}", "test": "slope", "source": "lab",
                         "orientation": o, "angle_deg": a, "angle_deg_u": 0.1,
                         "mu": math.tan(math.radians(a)),
                         "mu_u": 0.1 * math.pi / 180 / math.cos(math.radians(a)) ** 2,
                         "flags": ""})
    pile = p["stacking_test"]["bench_angle_deg"]
    for r in range(1, 4):
        left, right = pile + rng.normal(0, 0.6), pile + rng.normal(0, 0.6)
        rows.append({"run_id": f"pile_r{r}", "test": "pile", "source": "lab",
                     "angle_left_deg": left, "angle_left_deg_u": 0.4, "angle_right_deg": right,
                     "angle_right_deg_u": 0.4, "angle_deg": (left + right) / 2,
                     "angle_deg_u": 0.3, "flags": "" if r != 3 else "asymmetric_pile"})
    t = p["throw_test"]
    for rpm, d in zip(t["rpm"], t["bench_distance_mm"]):
        for r in range(1, 3):
            dist = d * (1 + rng.normal(0, 0.02))
            ang = 8.0 + rng.normal(0, 0.5)
            v = _launch_speed(dist, ang)
            rows.append({"run_id": f"throw_{rpm}_r{r}", "test": "throw", "source": "lab",
                         "rpm": rpm, "distance_mm": dist, "distance_mm_u": 6.0,
                         "launch_speed_mps": v, "launch_speed_mps_u": 0.05,
                         "launch_angle_deg": ang, "launch_angle_deg_u": 0.4, "flags": ""})
    cols = ["run_id", "test", "source", "surface", "release_height_mm", "orientation", "rpm"]
    df = pd.DataFrame(rows)
    return df[cols + [c for c in df.columns if c not in cols]]


OUTLET_MM = 250.0   # height of the outlet above the landing level (example geometry)


def _launch_speed(dist_mm, ang_deg):
    # drag-free projectile from height h landing at distance d (Halliday, Physics, ch. 4)
    d, h, th = dist_mm / 1000, OUTLET_MM / 1000, math.radians(ang_deg)
    return math.sqrt(G * d * d / (2 * math.cos(th) ** 2 * (h + d * math.tan(th))))


def _summary(meas) -> pd.DataFrame:
    from pipelines.report.sections.bench import _summarise

    return pd.concat([_summarise(meas, t) for t in ("bounce", "slope", "pile", "throw")],
                     ignore_index=True)


def _overlays(d: Path, meas, rng):
    import cv2

    d.mkdir(exist_ok=True)
    first = meas.assign(_c=meas["surface"].fillna("") + meas["orientation"].fillna("")
                        + meas["rpm"].fillna(0).astype(str)).groupby(["test", "_c"]).head(1)
    for _, r in first.groupby("test").head(2).iterrows():
        img = np.full((300, 420, 3), 236, np.uint8)
        for x in range(0, 420, 20):
            cv2.line(img, (x, 0), (x, 299), (215, 215, 215), 1)
        for y in range(0, 300, 20):
            cv2.line(img, (0, y), (419, y), (215, 215, 215), 1)
        if r["test"] == "pile":
            pts = np.array([[40, 260], [210, 170], [380, 260]], np.int32)
            cv2.fillPoly(img, [pts], (70, 120, 60))
            cv2.line(img, (40, 262), (210, 172), (0, 0, 255), 2)
            cv2.line(img, (210, 172), (380, 262), (0, 0, 255), 2)
        elif r["test"] == "throw":
            xs = np.linspace(30, 400, 14)
            for i, x in enumerate(xs):
                y = int(60 + 0.0016 * (x - 30) ** 2)
                cv2.ellipse(img, (int(x), y), (9, 4), 15 + 9 * i, 0, 360, (60, 110, 60), -1)
                cv2.circle(img, (int(x), y), 3, (0, 0, 255), -1)
        else:
            cv2.rectangle(img, (0, 250), (419, 299), (150, 150, 160), -1)
            cv2.ellipse(img, (210, 140), (38, 14), 20, 0, 360, (60, 110, 60), -1)
            cv2.ellipse(img, (210, 140), (40, 16), 20, 0, 360, (0, 0, 255), 2)
            cv2.drawMarker(img, (210, 140), (255, 0, 0), cv2.MARKER_CROSS, 14, 2)
        cv2.putText(img, str(r["run_id"]), (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                    (30, 30, 30), 1, cv2.LINE_AA)
        cv2.imwrite(str(d / f"{r['run_id']}.png"), img)


# ---------------------------------------------------------------- calibration (paper)
def _sweep_step(d: Path, x, y, xname, yname, measured, measured_u, note_):
    """Quadratic sweep fit and inversion, with the inverted value's uncertainty from the
    measurement and the fit residual by first-order propagation (GUM, JCGM 100:2008, 5.1.2)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    d.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({xname: x, yname: y}).to_csv(d / "design.csv", index=False)
    c = np.polyfit(x, y, 2)
    fitted = np.polyval(c, x)
    ss_res, ss_tot = float(np.sum((y - fitted) ** 2)), float(np.sum((y - y.mean()) ** 2))
    roots = np.roots(c - [0, 0, measured])
    roots = roots[np.isreal(roots)].real
    inv = float(roots[np.argmin(np.abs(roots - x.mean()))])
    s_fit = math.sqrt(ss_res / max(len(x) - 3, 1))
    slope = 2 * c[0] * inv + c[1]
    u = math.hypot(measured_u, s_fit) / abs(slope)
    fit = {"parameter": xname, "response": yname,
           "equation": f"{yname} = {c[0]:.5g}·x² {c[1]:+.5g}·x {c[2]:+.5g}",
           "coefficients": {"x^2": c[0], "x": c[1], "1": c[2]},
           "r2": 1 - ss_res / ss_tot if ss_tot else 1.0, "measured": measured,
           "measured_u": measured_u, "inverted": inv, "inverted_u": u, "note": note_}
    (d / "fit.json").write_text(json.dumps(fit, indent=1))
    return inv, u


def _calibration(out: Path, p, meas):
    st = out / "steps"
    steps, params = [], {}
    s = p["slope_test"]
    eq = s["eq2"]
    lv = np.array(s["sim_csf_levels"])
    # Table 2's printed angles do not follow Eq. 2 (paper_tables.json notes): the design shows
    # Eq. 2's values, which give the paper's 0.372 at 22.40 deg
    ang = eq["a"] * lv ** 2 + eq["b"] * lv + eq["c"]
    inv, u = _sweep_step(st / "1_slope_csf", lv, ang, "stalk_steel_csf", "angle_deg",
                         s["bench_angle_deg"]["mean"], 0.05, "angles from Eq. 2")
    params["stalk_steel_csf"] = (inv, u)
    steps.append({"name": "1_slope_csf", "test": "slope", "parameters": ["stalk_steel_csf"]})
    for i, (key, name, par) in enumerate((
            ("bounce_stalk_steel", "2_bounce_steel_cr", "stalk_steel_cr"),
            ("bounce_stalk_stalk", "3_bounce_stalk_cr", "stalk_stalk_cr")), 2):
        b = p[key]
        h1 = dict(zip(b["bench_release_mm"], b["bench_bounce_mm"]))[b["sim_release_mm"]]
        inv, u = _sweep_step(st / name, b["sim_cr_levels"], b["sim_bounce_mm"], par, "H1_mm",
                             h1, 1.5, f"release {b['sim_release_mm']} mm")
        params[par] = (inv, u)
        steps.append({"name": name, "test": "bounce", "parameters": [par]})
    stk = p["stacking_test"]
    names = ["stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf"]
    sa = stk["steepest_ascent"]
    (st / "4_pile_steepest_ascent").mkdir(parents=True, exist_ok=True)
    pd.DataFrame({names[0]: sa["X1"], names[1]: sa["X2"], names[2]: sa["X3"],
                  "angle_deg": sa["angle_deg"], "rel_error_pct": sa["rel_error_pct"]}).to_csv(
        st / "4_pile_steepest_ascent" / "design.csv", index=False)
    steps.append({"name": "4_pile_steepest_ascent", "test": "pile", "parameters": names})
    # CCD of Table 7: coded -> actual with the level table (centre, step of one code unit)
    lv = stk["ccd_levels"]
    coded = np.array(stk["ccd_runs_coded"], float)
    actual = np.column_stack([lv[k][2] + coded[:, j] * (lv[k][3] - lv[k][2])
                              for j, k in enumerate(("X1", "X2", "X3"))])
    y = np.array(stk["ccd_rel_error_pct"])
    d = st / "5_pile_ccd"
    d.mkdir(parents=True, exist_ok=True)
    des = pd.DataFrame({"run": np.arange(1, len(y) + 1)})
    for j, k in enumerate(("X1", "X2", "X3")):
        des[f"{k}_coded"] = coded[:, j]
    for j, n in enumerate(names):
        des[n] = actual[:, j].round(4)
    des["rel_error_pct"] = y
    des.to_csv(d / "design.csv", index=False)
    # full quadratic by ordinary least squares in actual units (statsmodels would give the same)
    terms = ["intercept", "X1", "X2", "X3", "X1X2", "X1X3", "X2X3", "X1^2", "X2^2", "X3^2"]
    a1, a2, a3 = actual.T
    X = np.column_stack([np.ones_like(a1), a1, a2, a3, a1 * a2, a1 * a3, a2 * a3,
                         a1 ** 2, a2 ** 2, a3 ** 2])
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    r2 = 1 - np.sum((y - X @ beta) ** 2) / np.sum((y - y.mean()) ** 2)
    (d / "fit.json").write_text(json.dumps({
        "factors": names, "response": "rel_error_pct", "units": "actual",
        "coefficients": dict(zip(terms, beta.tolist())), "r2": r2,
        "equation": "full quadratic in X1 = stalk_stalk_csf, X2 = stalk_stalk_crf, "
                    "X3 = stalk_steel_crf (OLS on Table 7)",
        "bounds": {n: stk["bounds"][k] for n, k in zip(names, ("X1", "X2", "X3"))}}, indent=1))
    rows = []
    for src, v in stk["anova_table8"].items():
        if not isinstance(v, dict):
            continue
        ms = v.get("ms", v["ss"] / v["df"] if v.get("df") else None)
        pv = v.get("p")
        rows.append({"source": src, "sum_sq": v["ss"], "df": v["df"], "mean_sq": ms,
                     "F": v.get("F"), "p": pv})
    pd.DataFrame(rows).to_csv(d / "anova.csv", index=False)
    opt = stk["optimum"]
    (d / "optimum.json").write_text(json.dumps({
        "parameters": opt, "response": stk["sim_rel_error_at_optimum_pct"],
        "note": "the paper's optimum; response is its confirmation run's relative error (%)"},
        indent=1))
    steps.append({"name": "5_pile_ccd", "test": "pile", "parameters": names})
    # stacking parameters: no interval from one pile angle (not identifiable); the CCD bounds
    cal = {"parameters": {}, "provenance": {"campaign": "paper sequence (Tables 2-8)",
                                            "source": "pipelines/data/paper_tables.json"},
           "steps": steps}
    for n, (v, u) in params.items():
        cal["parameters"][n] = {"value": round(v, 4), "uncertainty": round(u, 4),
                                "interval": [round(v - 2 * u, 4), round(v + 2 * u, 4)],
                                "pinned_by_data": True}
    for n, k in zip(names, ("X1", "X2", "X3")):
        lo, hi = stk["bounds"][k]
        cal["parameters"][n] = {"value": opt[n], "uncertainty": round((hi - lo) / math.sqrt(12), 4),
                                "interval": [lo, hi], "pinned_by_data": n == names[0]}
    (out / "calibration.json").write_text(json.dumps(cal, indent=1))


def _verification(out: Path, p):
    rows = [{"test": "slope", "condition": "all", "quantity": "angle_deg",
             "bench": p["slope_test"]["bench_angle_deg"]["mean"],
             "simulation": p["slope_test"]["sim_angle_at_calibrated_deg"]}]
    rows[0]["rel_error_pct"] = round(100 * abs(rows[0]["simulation"] - rows[0]["bench"])
                                     / rows[0]["bench"], 2)
    for surf, key in (("steel", "bounce_stalk_steel"), ("stalk", "bounce_stalk_stalk")):
        b = p[key]
        for h, be, si, re in zip(b["bench_release_mm"], b["bench_bounce_mm"],
                                 b["sim_bounce_at_calibrated_mm"], b["sim_rel_error_pct"]):
            rows.append({"test": "bounce", "condition": f"surface={surf};release_height_mm={h}",
                         "quantity": "H1_mm", "bench": be, "simulation": si,
                         "rel_error_pct": re})
    s = p["stacking_test"]
    rows.append({"test": "pile", "condition": "all", "quantity": "angle_deg",
                 "bench": s["bench_angle_deg"], "simulation": s["sim_angle_at_optimum_deg"],
                 "rel_error_pct": s["sim_rel_error_at_optimum_pct"]})
    t = p["throw_test"]
    for rpm, be, si, re in zip(t["rpm"], t["bench_distance_mm"], t["sim_distance_mm"],
                               t["rel_error_pct_table9"]):
        rows.append({"test": "throw", "condition": f"rpm={rpm}", "quantity": "distance_mm",
                     "bench": be, "simulation": si, "rel_error_pct": re})
    pd.DataFrame(rows).to_csv(out / "verification.csv", index=False)


def _flight(dist_mm, ang_deg, n=40):
    v = _launch_speed(dist_mm, ang_deg)
    th = math.radians(ang_deg)
    vx, vy = v * math.cos(th), v * math.sin(th)
    tl = dist_mm / 1000 / vx
    t = np.linspace(0, tl, n)
    return t, 1000 * vx * t, 1000 * (vy * t - 0.5 * G * t * t)


def _trajectories(p, meas, rng, sim: bool) -> pd.DataFrame:
    parts = []
    th = meas[meas["test"] == "throw"]
    for _, r in th.groupby("rpm").head(1).iterrows():
        t, x, y = _flight(r["distance_mm"], r["launch_angle_deg"], 22)
        parts.append(pd.DataFrame({"run_id": r["run_id"], "test": "throw", "source": "lab",
                                   "rpm": r["rpm"], "t_s": t, "x_mm": x + rng.normal(0, 4, t.size),
                                   "y_mm": y + rng.normal(0, 4, t.size)}))
    if sim:
        tt = p["throw_test"]
        for rpm, d in zip(tt["rpm"], tt["sim_distance_mm"]):
            t, x, y = _flight(d, 8.0, 60)
            parts.append(pd.DataFrame({"run_id": f"sim_throw_{rpm}", "test": "throw",
                                       "source": "sim", "rpm": rpm, "t_s": t, "x_mm": x,
                                       "y_mm": y}))
    # bounce height-time series: free fall, impact, rebound to H1 (sqrt(2 g H) speeds)
    for src, h1 in (("lab", 99.8), ("sim", 97.9)):
        h0 = 350.0
        t0 = math.sqrt(2 * h0 / 1000 / G)
        v1 = math.sqrt(2 * G * h1 / 1000)
        t = np.linspace(0, t0 + 2 * v1 / G, 90)
        h = np.where(t < t0, h0 - 500 * G * t ** 2,
                     1000 * (v1 * (t - t0) - 0.5 * G * (t - t0) ** 2))
        if src == "lab":
            h = h + rng.normal(0, 1.0, t.size)
        parts.append(pd.DataFrame({"run_id": f"{src}_bounce_steel_350", "test": "bounce",
                                   "source": src, "t_s": t, "x_mm": 0.0, "height_mm": h}))
    return pd.concat(parts, ignore_index=True)


# ---------------------------------------------------------------- compare and diagnose
def _compare(out: Path, meas, rng):
    from pipelines.report.sections._common import cond_label, CONDITIONS

    rows = []
    s = _summary(meas)
    for _, r in s.iterrows():
        if r["quantity"] not in ("H1_mm", "angle_deg", "distance_mm"):
            continue
        cols = [c for c in CONDITIONS[r["test"]] if c in r.index]
        mu = r["std"] / math.sqrt(r["n"]) if r["n"] > 1 else 1.0
        bias = 0.0
        if r["test"] == "throw":   # the baseline model lacks air drag: error grows with rpm
            bias = 0.0004 * (r["rpm"] - 300) * r["mean"]
        pred = r["mean"] * (1 + rng.normal(0, 0.01)) + bias
        pu = 0.01 * r["mean"]
        err = pred - r["mean"]
        z = err / math.hypot(mu, pu)
        rows.append({"test": r["test"], "condition": cond_label(r, cols),
                     "quantity": r["quantity"], "measured_mean": r["mean"], "measured_u": mu,
                     "predicted": pred, "predicted_u": pu, "error": err,
                     "rel_error": err / r["mean"], "flag": abs(z) > 1.96})
    c = pd.DataFrame(rows)
    c.to_csv(out / "compare.csv", index=False)
    from scipy.stats import linregress

    tr = []
    for var, test, q in (("rpm", "throw", "distance_mm"),
                         ("release_height_mm", "bounce", "H1_mm")):
        g = c[(c["test"] == test) & (c["quantity"] == q)]
        x = g["condition"].str.extract(fr"{var}=([0-9.]+)")[0].astype(float)
        res = linregress(x, g["error"])
        sig = res.pvalue < 0.05
        stmt = (f"the {test} {q} error (model - lab) grows with {var}: slope "
                f"{res.slope:+.3g} mm per {var}, p = {res.pvalue:.2g}" if sig else
                f"no significant trend of the {test} {q} error with {var} (p = {res.pvalue:.2g})")
        tr.append({"test": test, "quantity": q, "condition": var, "slope": res.slope,
                   "p_value": res.pvalue, "n": len(g), "significant": sig, "statement": stmt})
    pd.DataFrame(tr).to_csv(out / "trends.csv", index=False)


def _diagnose(out: Path):
    ranked = [
        {"effect": "quadratic_drag", "parameters": {"cd": 1.12}, "error_before": 0.148,
         "error_after": 0.021, "delta_bic": -41.3, "p_value": 2.1e-7},
        {"effect": "linear_drag", "parameters": {"k_per_s": 0.9}, "error_before": 0.148,
         "error_after": 0.046, "delta_bic": -22.8, "p_value": 4.0e-5},
        {"effect": "chamber_air_jet", "parameters": {"u_mps": -1.4, "decay_mm": 300},
         "error_before": 0.148, "error_after": 0.083, "delta_bic": -6.1, "p_value": 0.012},
        {"effect": "velocity_dependent_restitution", "parameters": {"v0_mps": 2.0},
         "error_before": 0.148, "error_after": 0.146, "delta_bic": 2.9, "p_value": 0.61},
        {"effect": "wet_cohesion", "parameters": {"ced_j_m3": 0.0}, "error_before": 0.148,
         "error_after": 0.148, "delta_bic": 3.1, "p_value": 0.98}]
    (out / "diagnosis.json").write_text(json.dumps({
        "ranked": ranked, "missing_effect": "quadratic_drag",
        "verdict": "Missing effect: quadratic_drag. Switching it on removes 86 % of the throw "
                   "distance error (RMS relative error 14.8 % -> 2.1 %); the other candidates "
                   "explain less and linear drag fits worse for one parameter."}, indent=1))
    rows = []
    for v, eff, f in (("v0", "baseline", 1.0), ("v1", "quadratic_drag", 0.18),
                      ("v2", "quadratic_drag+refit", 0.12)):
        for rpm, base in zip((400, 500, 600, 700), (0.04, 0.08, 0.12, 0.16)):
            rows.append({"version": v, "effects": eff, "parameters": "calibration.json",
                         "test": "throw", "condition": f"rpm={rpm}", "error": base * f})
        for h in (300, 350, 400):
            rows.append({"version": v, "effects": eff, "parameters": "calibration.json",
                         "test": "bounce", "condition": f"surface=steel;release_height_mm={h}",
                         "error": 0.025 * (1.0 if v == "v0" else 0.9)})
    pd.DataFrame(rows).to_csv(out / "ledger.csv", index=False)
