"""Coverage of the diagnosis' 95 % intervals on data its error model was not chosen on.

Three kinds of independent data, none of them what the error model was chosen on (that was
``pipelines.heldout`` set-ups a, b, c with seeds 500-539; this script uses seeds from 700 and
two camera set-ups, d and e, defined here and not looked at while choosing):

* ``heldout``: labs of ``pipelines.heldout`` (its own drag, jet, lift and restitution physics
  and a filmed lab's errors: centroid noise, a tumbling wobble, misplaced lines, a scale
  error, trial-to-trial scatter of e) at the measurement level, set-ups a-e;
* ``dem_media``: throw labs made by the DEM (``pipelines.render_lab.hidden``), rendered to
  video by ``kgvision.synth`` with other cameras (frame rate, resolution, noise, blur) and
  measured by the vision as ``kg measure`` does; each lab is scored under ``--marks`` fresh
  draws of the lab's hand marking of the outlet and floor lines (+-0.5 px) and of a 0.1 %
  scale error (the tracked points through ``measure_throw`` again, as ``kg measure`` calls
  it), which the renderer itself leaves exact;
* ``realistic``: bounce videos of ``kgvision.synth.realistic`` (perspective, lens distortion,
  rolling shutter, H.264/MJPG/cine; 30-1000 fps), measured by the vision: per run its e
  (the interval of ``pipelines.models.bounce_e_interval``: each term with its own
  distribution), H0, H1, release tilt, rebound vx, H2 and e2 against the rendered motion's;
* ``slope``: DEM slopes (the quick lab's protocol) filmed by two other cameras and measured
  by the vision; truth the DEM's onset angle;
* ``pile``: quick DEM piles photographed from each of their views by two other cameras and
  their funnel filmed by two; the angles, height, base width, height ratio, flanks and the
  emptying time against the DEM silhouette's and the DEM's.

Kinds of interval, per group of observables (throw heights and times at the stations, throw
distance, bounce e):

* ``truth``: the measured value's 95 % interval (the u the comparison uses: the vision's,
  the pooled track residuals, the lines and scale, the quadratic's lack of fit, the pooled
  repeat scatter) holds the true value;
* ``predictive``: the interval of the diagnosed model's prediction (the measured u, the
  launch state's propagated covariance and the fitted model discrepancy) holds the measured
  value, for the model the diagnosis settles on (the baseline, or the effect it found);
  throw labs only (a bounce lab's DEM replay takes minutes).

Each row gives n intervals over k folders and the coverage with its 95 % interval: errors of
one folder are correlated (its lines, its scale, its fitted discrepancy), so the interval is
the cluster-robust one of a ratio estimator over folders (Cochran 1977, Sampling Techniques,
eq. 6.13), wider than a binomial one over the n intervals. Target: 90-98 % in each row.
The last line is the figure (the smallest and largest coverage over the rows), with the CPU
other processes used during the run (kgsim.sysload).

    PYTHONPATH=$PWD python3 bench/diagnosis_coverage.py [--seeds 1] [--truth-seeds 12]
        [--media-labs 6] [--marks 25] [--realistic 8] [--quick]
        [--slope-seeds 8] [--slope-seed 700] [--piles 1] [--pile-seed 700] [--pile-store DIR]
        [--realistic-seed 700] [--realistic-share K/N]
        [--parts heldout,media,realistic,slope,pile] [--tests throw,bounce]
        [--tables-from a.csv,b.csv]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

Z95 = 1.959963984540054
SEED0 = 700                  # the error model was chosen on seeds 500-539


def _setups():
    """Set-ups a-c of pipelines.heldout and two more (d: a slow coarse camera with more
    blur; e: a fast fine one, a longer drop and harder throws)."""
    from pipelines.heldout import SETUPS

    s = dict(SETUPS)
    s["d"] = dataclasses.replace(s["a"], fps=60.0, mm_per_px=2.4, px_sigma=0.55, wobble_px=0.45,
                                 line_err_px=0.25, drop_mm=320.0, eta=0.49, angle_deg=15.0,
                                 spin_rad_s=45.0, rpms=(400, 550, 700), throws_per_rpm=3,
                                 heights=(200, 300, 400, 500), bounces_per_height=3,
                                 e_scatter=0.015, e_noise=0.004, e_u_quoted=0.002)
    s["e"] = dataclasses.replace(s["a"], fps=400.0, mm_per_px=0.9, px_sigma=0.3, wobble_px=0.2,
                                 line_err_px=0.28, drop_mm=400.0, eta=0.53, angle_deg=10.0,
                                 spin_rad_s=65.0, rho_p=620.0, rpms=(450, 550, 650),
                                 throws_per_rpm=3, heights=(120, 260, 400, 540),
                                 bounces_per_height=3, e_scatter=0.009, e_noise=0.002,
                                 e_u_quoted=0.001)
    return s


def _row(source, kind, folder, group, quantity, err, u, half=None):
    """One interval: covered where |err| <= ``half``, the interval's half-width (1.96 u, a
    normal's, where it is not given); ``z = err / u`` kept for the rms."""
    z = err / u if u > 0 else math.inf
    half = Z95 * u if half is None else half
    return {"source": source, "kind": kind, "folder": folder, "group": group,
            "quantity": quantity, "covered": bool(abs(err) <= half), "z": z, "err": err,
            "u": u, "k": half / u if u > 0 else math.nan}


def _heldout_truth(observed, truth, folder):
    from pipelines.uncertainty import quantity_group

    out = []
    tr = truth.set_index("run_id")
    for _, row in observed.iterrows():
        g = quantity_group(row["test"], row["quantity"])
        if row["test"] == "throw":
            rid = row["condition"].split("run=")[-1]
            if rid not in tr.index or row["quantity"] not in tr.columns:
                continue
            true = tr.loc[rid, row["quantity"]]
        else:
            h = float(row["condition"].split("release_height_mm=")[-1])
            ids = [r for r in tr.index if r.startswith(f"bounce_steel_{h:g}_")]
            true = tr.loc[ids, "e"].mean()
        if np.isfinite(true) and np.isfinite(row["u"]):
            out.append(_row("heldout", "truth", folder, g, row["quantity"],
                            row["mean"] - true, row["u"]))
    return out


def _predictive(d, model, observed, folder, source):
    from pipelines.compare import compare
    from pipelines.uncertainty import blocks_for, quantity_group

    if d.status == "found":
        r = d.ranked[0]
        t = compare(observed, model(r["refitted_baseline"], r["effect"], r["parameters"]),
                    with_trends=False).table
        em = r["error_model"]
    else:
        t = compare(observed, model(d.baseline["params"], None, {}), with_trends=False).table
        em = d.baseline["error_model"]
    b = blocks_for(t, model)
    sd = {g["group"]: g["discrepancy_sd"] for g in em["groups"]}
    var = np.zeros(len(t))
    for ii, C in zip(b.idx, b.cov):
        var[ii] = np.diag(C)
    out = []
    for i, row in t.iterrows():
        g = quantity_group(row["test"], row["quantity"])
        u = math.sqrt(var[i] + sd.get(g, 0.0) ** 2)
        err = row["predicted"] - row["measured_mean"]
        if math.isfinite(err):
            out.append(_row(source, "predictive", folder, g, row["quantity"], err, u))
    return out, [{"folder": folder, "group": g["group"], "discrepancy_sd": g["discrepancy_sd"],
                  "total_u": g.get("total_u", math.nan)} for g in em["groups"]]


def heldout_part(truth_seeds, pred_seeds, setups, log, tests=("throw", "bounce")):
    from kgsim.experiments import Params
    from pipelines.diagnosis import run_diagnosis
    from pipelines.heldout import heldout_lab
    from pipelines.models import lab_model

    rows, disc = [], []
    for ie, effect in enumerate((None, "drag", "jet", "lift", "restitution")):
        for js, (name, su) in enumerate(setups.items()):
            lab_tests = ("bounce",) if effect == "restitution" else ("throw",)
            if lab_tests[0] not in tests:
                continue
            for k in range(truth_seeds):
                # a seed of pipelines.heldout draws a folder's lines, scale error and launch
                # scatter whatever the effect and set-up: one seed per folder keeps the
                # folders independent
                seed = SEED0 + 100 * ie + 20 * js + k
                folder = f"heldout:{effect or 'none'}:{name}:{seed}"
                table, traj, truth = heldout_lab(effect, su, seed, lab_tests)
                observed, model = lab_model((table, traj), Params())
                rows += _heldout_truth(observed, truth, folder)
                if effect != "restitution" and k < pred_seeds:
                    d, obs, model, _ = run_diagnosis(table, traj, Params())
                    got, dd = _predictive(d, model, obs, folder, "heldout")
                    rows += got
                    disc += [x | {"effect": effect or "none", "status": d.status} for x in dd]
                    log(f"  {folder:<28} {d.status:<16} {len(got)} predictive intervals")
    return rows, disc


# ----------------------------------------------------------------- DEM-made media

def _media_cameras():
    from kgvision.synth import ThrowCamera

    # two cameras unlike the fixed folders' 120 fps / 1.6 mm/px / 1040 px
    return {"m1": ThrowCamera(width_px=760, height_px=300, mm_per_px=2.0, fps=90.0,
                              outlet_y_px=60.0, drop_mm=300.0, noise_sigma=0.03,
                              blur_samples=9, jpeg_quality=75, exposure_s=1 / 400),
            "m2": ThrowCamera(width_px=1150, height_px=470, mm_per_px=1.3, fps=200.0,
                              outlet_y_px=80.0, drop_mm=300.0, noise_sigma=0.02,
                              blur_samples=5, jpeg_quality=85)}


def _station_truth(t, x, y, drop_mm, stations):
    out = {}
    for X in stations:
        if x.max() > X:
            out[f"h_at_{X:g}mm"] = float(np.interp(X, x, y)) + drop_mm
            out[f"t_at_{X:g}mm"] = float(np.interp(X, x, t))
    return out


def _remarked(res, d_out, d_floor, scale):
    """(table, trajectories) of a measured throw lab with its lines moved by ``d_out``
    (outlet x, y; px) and ``d_floor`` (px) and its scale multiplied by ``scale``: each run's
    tracked points through ``measure_throw`` again, as kgvision.lab does."""
    from kgvision.measure.throw import measure_throw

    rows, traj = [], []
    for r in res.records:
        if r.test != "throw" or r.t_s is None:
            continue
        c = dict(r.conditions)
        c["mm_per_px"] = float(c["mm_per_px"]) * scale
        c["outlet_x_px"] = float(c["outlet_x_px"]) + d_out[0]
        c["outlet_y_px"] = float(c["outlet_y_px"]) + d_out[1]
        c["floor_y_px"] = float(c["floor_y_px"]) + d_floor
        rec = measure_throw(np.asarray(r.provenance["points_px"], float), c["mm_per_px"],
                            (c["outlet_x_px"], c["outlet_y_px"]), c["floor_y_px"],
                            np.asarray(r.t_s, float), r.run_id, c)
        if not rec:
            continue
        rows.append(rec.to_row())
        traj.append(pd.DataFrame({"run_id": r.run_id, "t_s": rec.t_s, "x_mm": rec.x_mm,
                                  "y_mm": rec.y_mm}))
    return pd.DataFrame(rows), pd.concat(traj, ignore_index=True)


def media_part(n_labs, marks, log):
    """DEM-made throw labs rendered with other cameras and measured by the vision, each
    scored under ``marks`` independent draws of the lab's line marking and scale."""
    from pipelines.uncertainty import quantity_group
    from kgsim.experiments import Params
    from kgvision.lab import measure_lab
    from pipelines.models import STATIONS_MM, lab_model
    from pipelines.render_lab.from_dem import landing_crossing
    from pipelines.render_lab.hidden import DROP_MM, HiddenSpec, hidden_runs
    from kgvision.synth import write_lab
    from kgvision.synth._lab import run_rng

    cams = _media_cameras()
    effects = [HiddenSpec(None, {}), HiddenSpec("quadratic_drag", {"cd": 1.5})]
    rows = []
    with tempfile.TemporaryDirectory(prefix="kg_cov_") as tmp:
        for k in range(n_labs):
            spec = effects[k % len(effects)]
            cname = list(cams)[k // len(effects) % len(cams)]
            cam = cams[cname]
            seed = SEED0 + k
            runs, _ = hidden_runs(spec, ("throw",), seed, rpms=(400, 500, 600, 700),
                                  throws_per_rpm=2)
            runs = [dataclasses.replace(r, camera=cam, media="mp4") for r in runs
                    if r.motion.x_mm.max() < (cam.width_px - cam.outlet_x_px - 20) *
                    cam.mm_per_px]
            lab = Path(tmp) / f"lab{k}"
            write_lab(lab, runs, seed=seed)
            res = measure_lab(lab, progress=False)
            folder = f"dem_media:{spec.label()}:{cname}:{seed}"
            truth = {}
            for r in runs:
                m = r.motion
                t, x, y = (np.asarray(v, float) for v in (m.t_s, m.x_mm, m.y_mm))
                # the video's clock: frame k is filmed at t0 + k / fps, t0 the renderer's first
                # draw for a run with its camera and motion given (kgvision.synth._lab)
                t = t - run_rng(seed, r.run_id).uniform(0, 1 / cam.fps)
                truth[r.run_id] = _station_truth(t, x, y, DROP_MM, STATIONS_MM) | {
                    "distance_mm": landing_crossing(x, y, DROP_MM)}
            n0 = len(rows)
            for j in range(marks):
                # the lab's marking, drawn afresh on the same videos: the lines to +-0.5 px,
                # the scale to 0.1 % (what a lab states), through measure_throw as kg measure
                # calls it on the tracked points
                rng = np.random.default_rng([seed, 77, j])
                d_out = rng.uniform(-0.5, 0.5, 2)
                d_floor = rng.uniform(-0.5, 0.5)
                scale = 1 + 1e-3 * rng.standard_normal()
                observed, _ = lab_model(_remarked(res, d_out, d_floor, scale), Params())
                for _, o in observed.iterrows():
                    rid = o["condition"].split("run=")[-1]
                    true = truth.get(rid, {}).get(o["quantity"], math.nan)
                    if np.isfinite(true) and np.isfinite(o["u"]):
                        rows.append(_row("dem_media", "truth", folder,
                                         quantity_group("throw", o["quantity"]), o["quantity"],
                                         o["mean"] - true, o["u"]))
            log(f"  {folder:<40} {len(runs)} throws, {marks} markings, {len(rows) - n0} "
                f"intervals")
    return rows


def realistic_trials(n_per_setup, seed=SEED0):
    """The realistic bench's trials: ``n_per_setup`` of each kgvision.synth.realistic set-up,
    their free values drawn from ``seed`` (the same seed draws the same trials)."""
    from kgvision.synth import realistic as RS

    return [RS.setup_trial(name, f"{name}_s{k}", np.random.default_rng([seed, 13, i, k]))
            for i, name in enumerate(RS.SETUPS) for k in range(n_per_setup)]


def _realistic_extras_truth(tr) -> dict:
    """The extras of a realistic trial's motion as the ideal camera reads them
    (``kgvision.measure.extras.ideal_camera_extras``: heights above the first contact's
    centroid, the same definitions as the vision's)."""
    from kgvision.measure.extras import ideal_camera_extras
    from kgvision.synth import realistic as RS

    m = RS.trial_motion(tr)
    y = np.asarray(m.y_mm, float)
    dy = np.diff(y)
    i0 = int(np.flatnonzero(dy < 0)[0])
    ic = i0 + int(np.flatnonzero(dy[i0:] > 0)[0])
    ex = ideal_camera_extras(m.t_s, y - y[ic], m.x_mm,
                             None if tr.scene.obj == "ball" else m.angle_deg)
    return {k: ex[k] for k in ("release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2")}


def realistic_part(n_per_setup, log, lab=None, keep=None, seed=SEED0, runs_out=None,
                   share=(0, 1)):
    """Bounce videos of kgvision.synth.realistic, one e per run against the render's truth;
    ``lab``: a folder this function wrote before (its truth.csv beside the media) measured
    again instead of rendering (the rendering is most of the time; the same seeds draw the
    same videos: give the ``n_per_setup`` and ``seed`` it was written with, which also draw
    the extras' truth). ``runs_out``: a list that receives one dict per measured run (the record's
    values, u and provenance beside the truth), for the per-term analysis."""
    from kgvision.io import read_manifest
    from kgvision.lab import measure_run
    from kgvision.synth import realistic as RS
    from pipelines.models import (bounce_e_interval, bounce_measured_table,
                                  second_bounce_intervals)

    rows = []
    trials = realistic_trials(n_per_setup, seed)
    extras_truth = {tr.run_id: _realistic_extras_truth(tr) for tr in trials}
    with tempfile.TemporaryDirectory(prefix="kg_cov_r_") as tmp:
        if lab is not None:
            tmp = str(lab)
        else:
            RS.write_realistic_lab(tmp, trials, seed=seed)
            if keep:
                import shutil
                shutil.copytree(tmp, keep, dirs_exist_ok=True)
        truth = pd.read_csv(Path(tmp) / "truth.csv").set_index("run_id")
        for i_run, run in enumerate(read_manifest(tmp)):
            if i_run % share[1] != share[0]:
                continue                    # another process' share (--realistic-share)
            try:
                rec, _ = measure_run(run)
            except Exception as exc:                        # refused as a whole
                log(f"  realistic {run.run_id}: refused ({exc})")
                continue
            if not rec:
                log(f"  realistic {run.run_id}: refused ({getattr(rec, 'message', '')})")
                continue
            # the u the comparison gives one run's e (pipelines.models.bounce_measured_table)
            t1 = pd.DataFrame([{"run_id": run.run_id, "test": "bounce", "surface": "steel",
                                "release_height_mm": run.num("release_height_mm"),
                                "e": rec.e, "e_u": rec.e_u, "H0_mm": rec.H0_mm,
                                "H1_mm": rec.H1_mm,
                                "flags": ";".join(rec.flags)}])
            obs, _, excluded = bounce_measured_table(t1)
            if excluded or obs.empty:
                log(f"  realistic {run.run_id}: left out ({';'.join(rec.flags)})")
                continue
            u = float(obs["u"].iloc[0])
            setup = run.run_id.rsplit("_s", 1)[0]
            if runs_out is not None:
                tr = truth.loc[run.run_id]
                runs_out.append({"run_id": run.run_id, "setup": setup, "flags": ";".join(rec.flags),
                                 "u_comparison": u}
                                | {k: getattr(rec, k) for k in (
                                    "H0_mm", "H0_mm_u", "H1_mm", "H1_mm_u", "e", "e_u",
                                    "mm_per_px", "mm_per_px_u", "t_release_s", "t_contact_s",
                                    "t_apex_s", "release_tilt_deg", "release_tilt_deg_u",
                                    "rebound_vx_mps", "rebound_vx_mps_u", "H2_mm", "H2_mm_u",
                                    "e2", "e2_u")}
                                | {"prov_" + k: v for k, v in rec.provenance.items()
                                   if isinstance(v, (int, float, str, tuple))}
                                | {"true_" + k: tr[k] for k in tr.index})
            err = rec.e - truth.loc[run.run_id, "e"]
            # its coverage interval: each term with its own distribution (the contact's
            # rectangular), pipelines.models.bounce_e_interval
            _u, half = bounce_e_interval(rec.e, rec.e_u, rec.H0_mm, rec.H1_mm)
            rows.append(_row("realistic", "truth", f"realistic:{run.run_id}", "bounce:e",
                             f"e@{setup}", err, u, half))
            # beside it, the same u taken as a normal's (1.96 u)
            rows.append(_row("realistic", "truth_normal_1.96u", f"realistic:{run.run_id}",
                             "bounce:e", f"e@{setup}", err, u))
            # beside it, the vision's own e_u alone (without the comparison's contact term)
            rows.append(_row("realistic", "truth_vision_u", f"realistic:{run.run_id}",
                             "bounce:e", f"e@{setup}", err, rec.e_u))
            # the record's other observables against the motion's own (the heights against
            # truth.csv; the tilt, the rebound's horizontal speed and the second bounce as
            # the ideal camera reads them from the rendered motion, kgvision.measure.extras)
            tru = {"H0_mm": truth.loc[run.run_id, "H0_mm"],
                   "H1_mm": truth.loc[run.run_id, "H1_mm"]} | extras_truth.get(run.run_id, {})
            # the second bounce's interval as the first bounce's e: with its contact's
            # height, rectangular (pipelines.models.second_bounce_intervals)
            sb = dict(zip(("H2_mm", "e2"), second_bounce_intervals(
                rec.H2_mm, rec.H2_mm_u, rec.e2, rec.e2_u,
                rec.provenance.get("second_fall_mm", math.nan))))
            for q in ("H0_mm", "H1_mm", "release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2"):
                v, uq, tv = (getattr(rec, q, math.nan), getattr(rec, q + "_u", math.nan),
                             tru.get(q, math.nan))
                if not all(map(math.isfinite, (v, uq, tv))):
                    continue
                if q in sb and all(map(math.isfinite, sb[q])):
                    rows.append(_row("realistic", "truth", f"realistic:{run.run_id}",
                                     f"bounce:{q}", f"{q}@{setup}", v - tv, *sb[q]))
                    # beside it, the vision's own u alone
                    rows.append(_row("realistic", "truth_vision_u", f"realistic:{run.run_id}",
                                     f"bounce:{q}", f"{q}@{setup}", v - tv, uq))
                else:
                    rows.append(_row("realistic", "truth", f"realistic:{run.run_id}",
                                     f"bounce:{q}", f"{q}@{setup}", v - tv, uq))
    return rows


# ----------------------------------------------------------------- DEM-made slope videos

def _slope_cameras():
    from kgvision.synth import SlopeCamera

    # two cameras unlike the DEM lab's 30 fps / 1.0 mm/px / 480 x 320 px (kg synth --from-dem):
    # a finer, faster one and a coarse, noisy one with harder compression
    return {"s1": SlopeCamera(width_px=680, height_px=420, mm_per_px=0.7, hinge_x_px=628.0,
                              hinge_y_px=350.3, fps=60.0, noise_sigma=0.010, jpeg_quality=90),
            "s2": SlopeCamera(width_px=340, height_px=240, mm_per_px=1.4, hinge_x_px=310.2,
                              hinge_y_px=200.7, fps=25.0, noise_sigma=0.02, jpeg_quality=70)}


def slope_part(n_seeds, log, seed0=SEED0):
    """DEM slopes (kgsim.experiments.run_slope, the quick lab's protocol: a tilt of 3 deg/s
    from 3 deg below the friction angle, the pair sliding 40 mm) rendered as videos by two
    other cameras and measured by the vision; truth: the DEM's onset angle."""
    from kgsim import experiments as X
    from kgvision.lab import measure_lab
    from kgvision.synth import SlopeMotion, SlopeRun, StalkShape, write_lab

    params = X.Params()
    cams = _slope_cameras()
    rows = []
    with tempfile.TemporaryDirectory(prefix="kg_cov_s_") as tmp:
        runs, truth = [], {}
        for k in range(n_seeds):
            for j, o in enumerate(("transverse", "longitudinal", "oblique")):
                rid = f"slope_{o}_{k}"
                # the hand's placement from a seed of this bench's own
                s_lab = int(np.random.SeedSequence([seed0, k, j, 97]).generate_state(1)[0])
                cfg = dataclasses.replace(X.config_for("slope", {"orientation": o}, True,
                                                       params), stop_slide_mm=40.0)
                rec = X.run_slope(cfg, params, seed=s_lab, run_id=rid)
                if not rec:
                    log(f"  slope {rid}: the DEM run failed ({rec})")
                    continue
                pv = rec.provenance
                t = np.asarray(rec.t_s)
                slide = np.where(t < rec.t_onset_s, 0.0, np.clip(np.asarray(pv["slip_mm"]), 0,
                                                                   None))
                motion = SlopeMotion(t, np.asarray(rec.plate_angle_deg), slide,
                                     t_onset_s=rec.t_onset_s)
                for cname, cam in cams.items():
                    runs.append(SlopeRun(run_id=f"{rid}_{cname}", orientation=o, mu=rec.mu,
                                         video=True, motion=motion, camera=cam,
                                         shape=StalkShape(24.0, pv["diameter_mm"])))
                    truth[f"{rid}_{cname}"] = rec.angle_deg
        lab = Path(tmp) / "slope"
        write_lab(lab, runs, seed=seed0)     # the videos' noise and clock: the seed's own
        res = measure_lab(lab, progress=False)
        for r in res.records:
            if r.test != "slope":
                continue
            if not math.isfinite(getattr(r, "angle_deg", math.nan)):
                log(f"  slope {r.run_id}: not measured")
                continue
            cname = r.run_id.rsplit("_", 1)[1]
            rows.append(_row("dem_slope", "truth", f"dem_slope:{r.run_id}", "slope:angle_deg",
                             f"angle_deg@{cname}", r.angle_deg - truth[r.run_id],
                             r.angle_deg_u))
        log(f"  DEM-made slope videos: {len(runs)} videos, {len(rows)} measured")
    return rows


# ----------------------------------------------------------------- DEM-made pile photos

PILE_QUANTITIES = ("angle_deg", "angle_left_deg", "angle_right_deg", "height_mm",
                   "base_width_mm", "height_ratio", "flank_left_h25_mm", "flank_left_h50_mm",
                   "flank_left_h75_mm", "flank_right_h25_mm", "flank_right_h50_mm",
                   "flank_right_h75_mm", "funnel_empty_s")


def _pile_cameras(prof):
    """Two cameras unlike the DEM lab's 0.42 mm/px photo (pipelines.render_lab.from_dem):
    a finer one and a coarse, noisy one with harder compression, each framing the whole
    silhouette; and two funnel cameras unlike its 250 fps."""
    from kgvision.synth import PileCamera
    from kgvision.synth._funnel import FunnelCamera

    out = {}
    for name, s, noise, q in (("p1", 0.30, 0.008, 95), ("p2", 0.65, 0.02, 75)):
        half = max(180.0, float(np.max(np.abs(prof.x_mm))) + 20.0)
        width = int(np.ceil(2 * (half + 15.0) / s))
        height = int(np.ceil(160.0 / s)) + 60
        out[name] = PileCamera(width_px=width, height_px=height, mm_per_px=s,
                               plate_row_px=height - 40.3, x_center_px=width / 2.0,
                               plate_halfwidth_mm=half, noise_sigma=noise, jpeg_quality=q,
                               n_protruding=0)
    funnel = {"p1": FunnelCamera(fps=500.0, mm_per_px=0.4, width_px=200, height_px=125,
                                 noise_sigma=1.5),
              "p2": FunnelCamera(fps=120.0, mm_per_px=0.7, width_px=92, height_px=58,
                                 noise_sigma=3.0)}
    return out, funnel


def _dem_pile(seed, store, log):
    """The quick DEM pile of ``seed`` (kgsim.experiments.simulate), kept in ``store`` (a
    folder; pickled) and taken from there where an earlier sitting left it: a pile costs
    minutes of CPU, its photos seconds."""
    import pickle
    from kgsim import experiments as X

    path = Path(store) / f"pile_{seed}.pkl" if store else None
    if path is not None and path.exists():
        with open(path, "rb") as f:
            return pickle.load(f)
    rec = X.simulate("pile", {}, X.Params(), seed=seed, quick=True, run_id=f"pile_s{seed}")
    if path is not None and rec:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            pickle.dump(rec, f)
    return rec


def pile_part(n_piles, log, seed0=SEED0, store=None):
    """Quick DEM piles (kgsim.experiments pile, the quick lab's protocol; seeds from
    ``seed0``, kept in ``store``) photographed from each of their views by two other
    cameras, their funnel's outlet filmed by two other cameras, measured by the vision;
    truth: what the pile code measures on the DEM's exact silhouette
    (pipelines.render_lab.from_dem.DemPileProfile) and the DEM's emptying time. The DEM's
    silhouette is itself read to its own pixel (``provenance["mm_per_px"]``, 0.5 mm): the
    interval compared is the measurement's u and that pixel's (a uniform, 1/sqrt(12) of it)
    in quadrature for the heights, widths and flank distances."""
    from kgvision.lab import measure_lab
    from kgvision.measure.extras import PILE_SHAPE, pile_shape
    from kgvision.synth import PileRun, write_lab
    from kgvision.synth._funnel import exit_times, render_funnel_video, write_video
    from pipelines.render_lab.from_dem import DemPileProfile

    rows = []
    with tempfile.TemporaryDirectory(prefix="kg_cov_p_") as tmp:
        lab = Path(tmp) / "pile"
        runs, truth, funnels, dem_px = [], {}, [], {}
        for k in range(n_piles):
            pid = f"pile{k}"
            rec = _dem_pile(seed0 + k, store, log)
            if not rec:
                log(f"  pile {pid}: the DEM run failed ({rec})")
                continue
            views = DemPileProfile.views_of(rec)
            cams, fcams = _pile_cameras(views[0])
            for cname, cam in cams.items():
                for j, prof in enumerate(views):
                    rid = f"{pid}_{cname}_view{j + 1}"
                    extra = {"pile_id": f"{pid}_{cname}", "mm_per_px": cam.mm_per_px}
                    if j == 0:
                        extra["funnel_media"] = f"pile/{pid}_{cname}_funnel.avi"
                        funnels.append((rec, fcams[cname], extra["funnel_media"], rid))
                    runs.append(PileRun(run_id=rid, profile=prof, camera=cam, extra=extra))
                    shape = pile_shape(prof.x_mm, prof.h_mm, 1.0, cam.mm_per_px)[0]
                    dem_px[rid] = float(rec.provenance.get("mm_per_px", 0.5))
                    truth[rid] = {"angle_left_deg": prof.angle_left_deg,
                                  "angle_right_deg": prof.angle_right_deg,
                                  "angle_deg": 0.5 * (prof.angle_left_deg
                                                      + prof.angle_right_deg)} | {
                        q: shape[q] for q in PILE_SHAPE}
                    if j == 0:
                        truth[rid]["funnel_empty_s"] = float(
                            rec.provenance.get("funnel_empty_s", math.nan))
        write_lab(lab, runs, seed=SEED0)
        for rec, fcam, path, rid in funnels:
            fo = np.asarray(rec.provenance.get("funnel_out_fraction", ()), float).reshape(-1, 2)
            ex = exit_times(fo[:, 0], fo[:, 1], int(rec.provenance.get("n_stalks", 0)))
            rng = np.random.default_rng([SEED0, len(path), 7])
            write_video(lab / path, render_funnel_video(ex, fcam, rng), fcam.fps)
        res = measure_lab(lab, progress=False)
        for r in res.records:
            if r.test != "pile" or r.run_id not in truth:
                continue
            cname = r.run_id.split("_")[1]
            for q in PILE_QUANTITIES:
                v, uq = getattr(r, q, math.nan), getattr(r, q + "_u", math.nan)
                tv = truth[r.run_id].get(q, math.nan)
                if q.endswith("_mm"):
                    # the DEM silhouette's own pixel: the truth is read to it
                    uq = math.hypot(uq, dem_px.get(r.run_id, 0.5) / math.sqrt(12.0))
                if all(map(math.isfinite, (v, uq, tv))):
                    rows.append(_row("dem_pile", "truth", f"dem_pile:{r.run_id}",
                                     f"pile:{q}", f"{q}@{cname}", v - tv, uq))
        log(f"  DEM-made pile photos: {len(runs)} photos, {len(res.records)} measured, "
            f"{len(rows)} intervals")
    return rows


# ----------------------------------------------------------------- the table

def coverage_table(df: pd.DataFrame, by) -> pd.DataFrame:
    """Coverage per ``by`` with the cluster-robust 95 % interval over folders (ratio estimator,
    Cochran 1977 eq. 6.13) and the number of folders."""
    out = []
    for key, g in df.groupby(by, sort=True):
        c = g.groupby("folder")["covered"].agg(["sum", "size"])
        n, k = int(c["size"].sum()), len(c)
        p = c["sum"].sum() / n
        if k > 1:
            se = math.sqrt(k / (k - 1) * np.sum((c["sum"] - p * c["size"]) ** 2)) / n
        else:
            se = math.sqrt(p * (1 - p) / n)
        # never narrower than a binomial interval over the n intervals (a folder of one)
        se = max(se, math.sqrt(max(p * (1 - p), 1.0 / n) / n))
        out.append(dict(zip(by, key if isinstance(key, tuple) else (key,))) |
                   {"n": n, "folders": k, "coverage_pct": 100 * p, "ci95_pct": 100 * Z95 * se,
                    "rms_z": float(np.sqrt(np.mean(np.minimum(g["z"] ** 2, 1e6))))})
    return pd.DataFrame(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=1,
                    help="diagnosed (predictive) held-out labs per effect and set-up")
    ap.add_argument("--truth-seeds", type=int, default=12,
                    help="held-out labs per effect and set-up for the truth intervals")
    ap.add_argument("--media-labs", type=int, default=6, help="DEM-made video labs")
    ap.add_argument("--marks", type=int, default=25,
                    help="draws of the line marking and scale per DEM-made lab")
    ap.add_argument("--realistic", type=int, default=8,
                    help="realistic bounce videos per camera set-up")
    ap.add_argument("--slope-seeds", type=int, default=8,
                    help="DEM slopes per orientation (each filmed by two cameras)")
    ap.add_argument("--piles", type=int, default=1,
                    help="quick DEM piles (each photographed from its 16 views by two "
                    "cameras; minutes of CPU each)")
    ap.add_argument("--pile-seed", type=int, default=SEED0,
                    help="the first DEM pile's seed (default %(default)s)")
    ap.add_argument("--pile-store", help="keep the DEM piles here (pickled) and take them "
                    "from here where an earlier sitting left them")
    ap.add_argument("--slope-seed", type=int, default=SEED0,
                    help="the seed that draws the DEM slopes' placements (default %(default)s)")
    ap.add_argument("--parts", default="heldout,media,realistic,slope,pile",
                    help="which data to score, comma-separated (heldout, media, realistic, "
                    "slope, pile)")
    ap.add_argument("--tests", default="throw,bounce",
                    help="the held-out labs' tests to score, comma-separated (throw, bounce)")
    ap.add_argument("--realistic-lab", help="measure this realistic lab folder (written by "
                    "an earlier sitting with --keep-realistic) instead of rendering one")
    ap.add_argument("--keep-realistic", help="copy the rendered realistic lab folder here")
    ap.add_argument("--realistic-seed", type=int, default=SEED0,
                    help="the seed that draws the realistic trials (default %(default)s)")
    ap.add_argument("--save-runs", help="write each measured realistic run (values, u, "
                    "provenance, truth; CSV) here")
    ap.add_argument("--realistic-share", default="0/1", metavar="K/N",
                    help="measure only the realistic runs K, K+N, K+2N, ... (to measure "
                    "a kept lab in N processes; --tables-from joins their --save files)")
    ap.add_argument("--tables-from", help="print the tables from these --save files "
                    "(comma-separated) instead of running anything")
    ap.add_argument("--save", help="write every interval (CSV) here")
    ap.add_argument("--quick", action="store_true",
                    help="a small run (2 truth seeds, set-ups a and d, one slope seed, no "
                    "media, realistic renders or pile): minutes")
    a = ap.parse_args(argv)
    if not 0 < a.truth_seeds <= 20 or a.seeds > a.truth_seeds:
        ap.error("--truth-seeds: 1-20, and --seeds at most --truth-seeds")
    from kgsim.sysload import busy_cpu_s

    b0, c0, w0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    setups = _setups()
    if a.quick:
        setups = {k: setups[k] for k in "ad"}
        a.truth_seeds, a.media_labs, a.realistic, a.slope_seeds, a.piles = 2, 0, 0, 1, 0

    def log(s):
        print(s, flush=True)

    parts = {x.strip() for x in a.parts.split(",")}
    tests = tuple(x.strip() for x in a.tests.split(","))
    if not parts <= {"heldout", "media", "realistic", "slope", "pile"} or \
            not set(tests) <= {"throw", "bounce"}:
        ap.error("--parts: heldout, media, realistic, slope, pile; --tests: throw, bounce")
    if a.tables_from:
        parts, disc = set(), []
        rows = pd.concat([pd.read_csv(f) for f in a.tables_from.split(",")],
                         ignore_index=True).to_dict("records")
    rows, disc = (heldout_part(a.truth_seeds, a.seeds, setups, log, tests)
                  if "heldout" in parts else (rows if a.tables_from else [], []))
    if a.media_labs and "media" in parts and "throw" in tests:
        rows += media_part(a.media_labs, a.marks, log)
    if (a.realistic or a.realistic_lab) and "realistic" in parts:
        runs_out = []
        k, n = (int(v) for v in a.realistic_share.split("/"))
        rows += realistic_part(a.realistic, log, a.realistic_lab, a.keep_realistic,
                               a.realistic_seed, runs_out, (k, n))
        if a.save_runs:
            pd.DataFrame(runs_out).to_csv(a.save_runs, index=False)
    if a.slope_seeds and "slope" in parts:
        rows += slope_part(a.slope_seeds, log, a.slope_seed)
    if a.piles and "pile" in parts:
        rows += pile_part(a.piles, log, a.pile_seed, a.pile_store)
    df = pd.DataFrame(rows)
    if a.save:
        df.to_csv(a.save, index=False)

    df["test"] = df["group"].str.split(":").str[0]
    fmt = {"coverage_pct": "{:.1f}".format, "ci95_pct": "+-{:.1f}".format,
           "rms_z": "{:.2f}".format}
    print("\nper observable (group of observables):")
    tab = coverage_table(df, ["source", "kind", "group"])
    print(tab.to_string(index=False, formatters=fmt))
    real = df[df.source == "realistic"]
    if not real.empty:
        print("\nrealistic bounce videos per camera set-up:")
        print(coverage_table(real, ["kind", "quantity"]).to_string(index=False, formatters=fmt))
    print("\nper test:")
    per_test = coverage_table(df, ["source", "kind", "test"])
    print(per_test.to_string(index=False, formatters=fmt))
    sel = df[(df.source == "heldout") & (df.kind == "truth") & (df.test == "throw")]
    if not sel.empty:
        print("\nper station (held-out truth):")
        print(coverage_table(sel, ["quantity"]).to_string(index=False, formatters=fmt))
    if disc:
        dd = pd.DataFrame(disc)
        print("\nfitted model discrepancy sd per group (median over the diagnosed labs; "
              "share of labs where it is zero):")
        print(dd.groupby("group").agg(median_sd=("discrepancy_sd", "median"),
                                      zero=("discrepancy_sd", lambda s: np.mean(s == 0)),
                                      labs=("folder", "size")).to_string(
            float_format=lambda x: f"{x:.4g}"))
    own = time.process_time() - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    # the figure: the intervals the comparison uses (the vision's own e_u is shown beside)
    fig = tab[~tab["kind"].isin(("truth_vision_u", "truth_normal_1.96u"))]
    lo, hi = fig["coverage_pct"].min(), fig["coverage_pct"].max()
    out = fig[(fig["coverage_pct"] < 90) | (fig["coverage_pct"] > 98)]
    ok = "within" if out.empty else "outside: " + ", ".join(
        f"{r.source} {r.kind} {r.group} {r.coverage_pct:.1f}" for r in out.itertuples())
    print(f"coverage of 95 % intervals on independent data: {lo:.1f}-{hi:.1f} % over "
          f"{len(fig)} rows, {len(df)} intervals, {df['folder'].nunique()} folders (target "
          f"90-98 %; {ok}; {time.perf_counter() - w0:.0f} s, own CPU {own:.0f} s, other "
          f"processes {other:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
