"""kg diagnose on hidden-effect labs: the verdict table of docs/diagnosis.md.

Default (held-out): labs drawn by ``pipelines.heldout``, a renderer independent of the
effect library (its own drag, jet, restitution and lift physics, integrator and filmed-lab
errors), over camera set-ups (``--setups``, ``pipelines.heldout.SETUPS``), seeds the tests do
not use (``--seeds``) and several strengths of each hidden effect. Each lab is diagnosed
against the paper's calibrated parameters (``pipelines.diagnosis.run_diagnosis``). The right
status: ``found`` for drag, jet and restitution (the library holds that physics: the best
candidate must be of it), ``none_explains`` for the Magnus lift (outside the library),
``nothing_missing`` for labs without an effect (throws and bounces). Per lab it prints the
status, the best candidate and the share of the error it removes, over the baseline's failing
observables, by five measures: ``own-`` the model's error with each throw replayed from the
launch state the model itself reads from the noise-free launch frames
(``pipelines.heldout.own_launch_error``: nothing the data cannot tell charged to it); ``mod-``
the model's own error (each throw replayed from its
TRUE launch state against the noise-free observables, ``pipelines.heldout.true_launch_error``;
a bounce's predicted e against the renderer's e before its trial scatter): no noise in it,
the measure docs/diagnosis.md judges by; ``tru-`` the diagnosis' prediction (each throw at the
launch state its data call for) against the noise-free observables
(``pipelines.heldout.truth_error``: the launch states fitted to noisy data carry part of the
noise into it); ``err-`` the RMS relative error against the measured values (noise and all);
``xs-`` the same beyond what the noise leaves (``excess_error_removed_frac``); and of the misfit
beyond the noise (``misfit-``: the fitted discrepancy). The last line counts the right
statuses and the labs whose true physics ranked first and removed >= 70 % of the error by each
measure, with the CPU other processes used (``kgsim.sysload``).

``--folders hidden_1,...`` diagnoses the fixed sample folders (sample_media/hidden_*, made by
the DEM) instead.

``--realistic N`` diagnoses N bounce labs rendered to video by ``kgvision.synth.realistic``
(perspective, lens distortion, rolling shutter, H.264/MJPG/cine, 30-1000 fps; one camera
set-up per lab, in turn) and measured as ``kg measure`` does, with nothing hidden: each
drop's e is the calibrated model's own (``pipelines.models.bounce_e`` with the paper's
parameters) at its height; right: ``nothing_missing``. ``--realistic-hidden restitution``
adds one lab per set-up whose e carries Thornton's (1997) speed dependence on top
(``pipelines.heldout.thornton_e``, v_y 0.15 m/s, 1 at a 350 mm drop); right: ``found`` with
a restitution candidate first (viscoelastic_restitution or power_restitution).

    PYTHONPATH=$PWD python3 bench/diagnose_hidden.py [--seeds 2] [--setups abc] [--seed0 900]
        [--effects drag,jet,restitution,lift,none,none_bounce] [--quick] [--strengths 'k_shape=3;gain=6']
        [--candidates air_jet --lift-gains 1,2,3] [--user-effects bench/jet_rungs.py --each]
    PYTHONPATH=$PWD python3 bench/diagnose_hidden.py --realistic 8 [--realistic-hidden
        restitution] [--heights 150,300,500] [--repeats 2]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the effect each sample folder was made with (sample_media/hidden_*/README); None: no effect,
# or one that is not a candidate (Magnus lift)
TRUTH = {"hidden_1": "quadratic_drag", "hidden_2": "viscoelastic_restitution",
         "hidden_3": "air_jet", "hidden_4": None, "hidden_5": None, "hidden_6": "cohesion"}

# held-out strengths: (label, renderer values); the renderer's defaults are the middle ones
STRENGTHS = {
    "drag": [("k_shape=1.5", {"k_shape": 1.5}), ("k_shape=2", {"k_shape": 2.0}),
             ("k_shape=3", {"k_shape": 3.0})],
    "jet": [("U0=12,L=0.3,w=0.06", {"U0": 12.0, "L": 0.3, "w": 0.06, "k_shape": 1.0}),
            ("U0=8,L=0.5,w=0.1", {"U0": 8.0, "L": 0.5, "w": 0.1, "k_shape": 1.0}),
            ("U0=16,L=0.2,w=0.04", {"U0": 16.0, "L": 0.2, "w": 0.04, "k_shape": 1.0})],
    "restitution": [("v_y=0.05", {"v_y": 0.05, "e0": 0.62}),
                    ("v_y=0.15", {"v_y": 0.15, "e0": 0.55})],
    "lift": [("gain=4", {"gain": 4.0}), ("gain=6", {"gain": 6.0}), ("gain=8", {"gain": 8.0})],
    "none": [("-", {})],
    "none_bounce": [("-", {})],
}
PHYSICS = {"drag": "drag", "jet": "jet", "restitution": "restitution"}
EXPECT = {"drag": "found", "jet": "found", "restitution": "found", "lift": "none_explains",
          "none": "nothing_missing", "none_bounce": "nothing_missing"}


def heldout_case(effect: str, values: dict, setup: str, seed: int,
                 candidates: list | None = None, extra: dict | None = None,
                 each: bool = False) -> dict:
    """Diagnose one held-out lab; returns the row the table prints. ``extra``: user
    candidates (``pipelines.diagnosis.load_user_effects``); ``each``: also, in ``row["each"]``,
    every ranked candidate's delta BIC, parameters and its ``mod-`` and ``own-`` shares (what
    each candidate would remove were it named)."""
    from kgsim.experiments import Params
    from pipelines.diagnosis import run_diagnosis
    from pipelines.heldout import (Hidden, heldout_lab, own_launch_error, true_launch_error,
                                  truth_error)

    bounce = effect in ("restitution", "none_bounce")
    hid = None if effect.startswith("none") else Hidden(effect, dict(values))
    table, traj, truth = heldout_lab(hid, setup, seed, ("bounce",) if bounce else ("throw",))
    d, _, model, _ = run_diagnosis(table, traj, Params(), candidate_names=candidates,
                                   extra=extra)
    best = d.ranked[0] if d.ranked else None
    row = {"effect": effect, "setup": setup, "seed": seed, "status": d.status,
           "right": d.status == EXPECT[effect], "best": best["effect"] if best else "-",
           "err_removed": best["error_removed_frac"] if best else float("nan"),
           "misfit_removed": best["misfit_removed_frac"] if best else float("nan"),
           "excess_removed": best.get("excess_error_removed_frac", float("nan")) if best
           else float("nan"),
           "dbic": best["delta_bic"] if best else float("nan"), "shape": ""}
    # the model error against the noise-free truth, before (the re-fitted baseline) and after
    # (the best candidate); throws only (a bounce's truth is its e, no station)
    for tag, prefix in (("truth", "nf_"), ("phys", "")):
        tb = truth_error(d.adjusted.get(None), d.error_keys, truth, prefix)
        ta = truth_error(d.adjusted.get(best["effect"]) if best else None, d.error_keys, truth,
                         prefix)
        row[f"{tag}_before"], row[f"{tag}_after"] = tb, ta
        row[f"{tag}_removed"] = 1 - ta / tb if tb > 0 else float("nan")
    # the model's own error: replayed from the true launch states
    tb = true_launch_error(model, d.error_keys, truth, None, None, d.baseline["params"])
    ta = (true_launch_error(model, d.error_keys, truth, best["effect"], best["parameters"],
                            best["refitted_baseline"]) if best else float("nan"))
    if bounce:
        # a bounce has no launch state: its prediction is the model's own, and the model
        # error is that prediction against the renderer's e before its trial scatter
        tb, ta = row["truth_before"], row["truth_after"]
    row["model_before"], row["model_after"] = tb, ta
    row["model_removed"] = 1 - ta / tb if tb > 0 else float("nan")
    # the model's error from the launch state it reads itself from the noise-free launch frames
    ob = own_launch_error(model, d.error_keys, truth, None, None, d.baseline["params"])
    oa = (own_launch_error(model, d.error_keys, truth, best["effect"], best["parameters"],
                           best["refitted_baseline"]) if best else float("nan"))
    if bounce:
        ob, oa = tb, ta
    row["own_before"], row["own_after"] = ob, oa
    row["own_removed"] = 1 - oa / ob if ob > 0 else float("nan")
    if each and not bounce:
        row["each"] = []
        for r in d.ranked:
            ta = true_launch_error(model, d.error_keys, truth, r["effect"], r["parameters"],
                                   r["refitted_baseline"])
            oa = own_launch_error(model, d.error_keys, truth, r["effect"], r["parameters"],
                                  r["refitted_baseline"])
            row["each"].append({
                "effect": r["effect"], "dbic": r["delta_bic"], "explains": r["explains"],
                "mismatch": r["explains_with_mismatch"], "parameters": r["parameters"],
                "model_removed": 1 - ta / tb if tb > 0 else float("nan"),
                "own_removed": 1 - oa / ob if ob > 0 else float("nan")})
    if effect in PHYSICS:
        row["first"] = bool(best) and best["physics"] == PHYSICS[effect]
        row["shape"] = (best or {}).get("shape", "")
    return row


def _heldout(a) -> int:
    import math

    from kgsim.sysload import busy_cpu_s

    b0, c0, t0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    effects = [e.strip() for e in a.effects.split(",") if e.strip()]
    cands = [c.strip() for c in a.candidates.split(",") if c.strip()] if a.candidates else None
    extra = None
    if a.user_effects:
        from pipelines.diagnosis import load_user_effects
        extra = load_user_effects([f for f in a.user_effects.split(",") if f.strip()])
    if a.lift_gains:
        STRENGTHS["lift"] = [(f"gain={g:g}", {"gain": g})
                             for g in (float(v) for v in a.lift_gains.split(","))]
    rows = []
    print(f"{'hidden':<12} {'strength':<20} su seed {'status':<16} ok {'best':<26} "
          f"{'own-':>5} {'mod-':>5} {'tru-':>5} {'err-':>5} {'xs-':>5} {'misfit-':>7} {'dBIC':>7}")
    for effect in effects:
        strengths = STRENGTHS[effect][:1] if a.quick else STRENGTHS[effect]
        if a.strengths:
            want = {w.strip() for w in a.strengths.split(";")}
            strengths = [s for s in strengths if s[0] in want or s[0] == "-"]
        for label, values in strengths:
            for setup in a.setups:
                for k in range(a.seeds):
                    seed = a.seed0 + 17 * k + (3 if setup == "b" else 7 if setup == "c" else 0)
                    r = heldout_case(effect, values, setup, seed, cands, extra, a.each)
                    r["strength"] = label
                    rows.append(r)
                    pct = lambda v: "   -" if not math.isfinite(v) else f"{100 * v:4.0f}%"
                    print(f"{effect:<12} {label:<20} {setup:<2} {seed:<4} {r['status']:<16} "
                          f"{'ok' if r['right'] else 'NO':<2} {r['best']:<26} "
                          f"{pct(r['own_removed']):>5} "
                          f"{pct(r['model_removed']):>5} {pct(r['truth_removed']):>5} "
                          f"{pct(r['err_removed']):>5} {pct(r['excess_removed']):>5} "
                          f"{pct(r['misfit_removed']):>7} {r['dbic']:7.1f}  own "
                          f"{100 * r['own_before']:.3g} -> {100 * r['own_after']:.3g} %, model "
                          f"{100 * r['model_before']:.3g} -> {100 * r['model_after']:.3g} %, "
                          f"truth {100 * r['truth_before']:.3g} -> "
                          f"{100 * r['truth_after']:.3g} %, physical "
                          f"{100 * r['phys_before']:.3g} -> {100 * r['phys_after']:.3g} %  "
                          f"{r['shape'][:70]}", flush=True)
                    for c in r.get("each", []):
                        ps = ", ".join(f"{k}={v:.4g}" for k, v in c["parameters"].items())
                        print(f"    {c['effect']:<24} dBIC {c['dbic']:7.1f} "
                              f"{'explains' if c['explains'] else 'mismatch' if c['mismatch'] else '-':<8} "
                              f"mod- {pct(c['model_removed']):>5} own- {pct(c['own_removed']):>5}  {ps}",
                              flush=True)
    right = sum(r["right"] for r in rows)
    inlib = [r for r in rows if r["effect"] in PHYSICS]
    first = sum(r.get("first", False) for r in inlib)
    seventy = sum(r.get("first", False) and r["err_removed"] >= 0.7 for r in inlib)
    worst = min((r["err_removed"] for r in inlib if r.get("first")), default=float("nan"))
    xs70 = sum(r.get("first", False) and r["excess_removed"] >= 0.7 for r in inlib)
    xworst = min((r["excess_removed"] for r in inlib if r.get("first")),
                 default=float("nan"))
    mo70 = sum(r.get("first", False) and r["model_removed"] >= 0.7 for r in inlib)
    mworst = min((r["model_removed"] for r in inlib if r.get("first")),
                 default=float("nan"))
    ow70 = sum(r.get("first", False) and r["own_removed"] >= 0.7 for r in inlib)
    oworst = min((r["own_removed"] for r in inlib if r.get("first")), default=float("nan"))
    tr70 = sum(r.get("first", False) and r["truth_removed"] >= 0.7 for r in inlib)
    tworst = min((r["truth_removed"] for r in inlib if r.get("first")),
                 default=float("nan"))
    own = (time.process_time() - c0) + sum(os.times()[2:4])
    other = max(0.0, busy_cpu_s() - b0 - own)
    print(f"held-out labs: right status {right}/{len(rows)}; true physics first "
          f"{first}/{len(inlib)}, removing >= 70 % of the model error (launch states the "
          f"model reads from the noise-free launch frames, noise-free observables) "
          f"{ow70}/{len(inlib)} (least {100 * oworst:.0f} %), of the model error (true launch states, "
          f"noise-free observables) {mo70}/{len(inlib)} (least {100 * mworst:.0f} %), of the "
          f"launch-adjusted prediction's error against the noise-free observables "
          f"{tr70}/{len(inlib)} (least {100 * tworst:.0f} %), of the raw error "
          f"{seventy}/{len(inlib)} (least "
          f"{100 * worst:.0f} %), of the error beyond the noise {xs70}/{len(inlib)} (least "
          f"{100 * xworst:.0f} %) ({time.perf_counter() - t0:.0f} s; other processes used "
          f"{other:.0f} CPU s)")
    return 0


def _folders(a) -> int:
    from kgsim.experiments import Params
    from kgsim.sysload import busy_cpu_s
    from pipelines.diagnosis import run_diagnosis
    from pipelines.models import measure_or_reuse

    b0, c0, t0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    first = tried = 0
    with tempfile.TemporaryDirectory() as tmp:
        for name in [f.strip() for f in a.folders.split(",") if f.strip()]:
            lab = ROOT / "sample_media" / name
            if not (lab / "runs.csv").is_file():
                print(f"{name}: no such sample folder, skipped")
                continue
            table, traj = measure_or_reuse(lab, Path(tmp) / name, progress=False)
            d = run_diagnosis(table, traj, Params())[0]
            best = d.ranked[0] if d.ranked else None
            line = f"{name}: {d.status}: {d.verdict.splitlines()[0][:90]}"
            if best:
                line += (f" | best {best['effect']} error {100 * best['error_before']:.2f} % -> "
                         f"{100 * best['error_after']:.2f} %, dBIC {best['delta_bic']:+.1f}")
            print(line, flush=True)
            if TRUTH.get(name):
                tried += 1
                first += bool(best) and best["effect"] == TRUTH[name]
    own = (time.process_time() - c0) + sum(os.times()[2:4])
    other = max(0.0, busy_cpu_s() - b0 - own)
    print(f"truth ranked first in {first} of {tried} folders with a candidate effect "
          f"({time.perf_counter() - t0:.0f} s; other processes used {other:.0f} CPU s)")
    return 0


REALISTIC_SEED0 = 1400          # not a seed the vision's or the diagnosis' constants were set on
THORNTON_VY = 0.15              # m/s, the strong held-out restitution strength


def realistic_lab(out, setup: str, seed: int, heights, repeats: int, hidden=None) -> dict:
    """Render one realistic bounce lab into ``out``: ``repeats`` drops per height in
    ``heights`` (mm) through the camera set-up ``setup`` (``kgvision.synth.realistic.SETUPS``),
    the other values of each trial drawn as ``setup_trial`` draws them. Each drop's e is the
    calibrated model's at that height, times Thornton's speed dependence if ``hidden`` is
    ``"restitution"``. Returns {run_id: e} (the rendered truth)."""
    import dataclasses
    import math

    import numpy as np

    from kgsim.experiments import Params
    from kgvision.synth import realistic as RS
    from pipelines.heldout import G, V_REF, thornton_e
    from pipelines.models import BounceCond, bounce_e

    p, trials, truth = Params(), [], {}
    for h in heights:
        for k in range(repeats):
            rid = f"bounce_steel_{h:g}_{k + 1}"
            tr = RS.setup_trial(setup, rid, np.random.default_rng([seed, int(h), k]))
            # the model's e at the drop's own release tilt, as kg diagnose replays it from the
            # measured tilt (a stalk set-up renders tilted drops; a ball has angle0_deg 0)
            e = bounce_e(BounceCond("steel", float(h)), p, [],
                         tilt_deg=abs(float(tr.angle0_deg)))[0]
            if hidden == "restitution":
                v = math.sqrt(2 * G * h / 1000)
                e *= thornton_e(v, THORNTON_VY) / thornton_e(V_REF, THORNTON_VY)
            trials.append(dataclasses.replace(tr, H0_mm=float(h), e=float(e)))
            truth[rid] = float(e)
    RS.write_realistic_lab(out, trials, seed=seed)
    return truth


def _realistic(a) -> int:
    import pandas as pd

    from kgsim.experiments import Params
    from kgsim.sysload import busy_cpu_s
    from kgvision.synth.realistic import SETUPS
    from pipelines.diagnosis import run_diagnosis
    from pipelines.models import measure_or_reuse

    b0, c0, t0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    heights = [float(x) for x in a.heights.split(",")]
    cases = [(None, SETUPS[i % len(SETUPS)], REALISTIC_SEED0 + i)
             for i in range(a.realistic_from, a.realistic_from + a.realistic)]
    if a.realistic_hidden:
        if a.realistic_hidden != "restitution":
            print("--realistic-hidden: only restitution", file=sys.stderr)
            return 2
        cases += [("restitution", s, REALISTIC_SEED0 + 100 + i) for i, s in enumerate(SETUPS)]
    expect = {None: "nothing_missing", "restitution": "found"}
    right = {None: [0, 0], "restitution": [0, 0]}
    first = 0
    for hidden, setup, seed in cases:
        with tempfile.TemporaryDirectory(prefix="kg_real_diag_") as tmp:
            lab, out = Path(tmp) / "lab", Path(tmp) / "out"
            realistic_lab(lab, setup, seed, heights, a.repeats, hidden)
            table, traj = measure_or_reuse(lab, out, progress=False)
            fl = table.get("flags", pd.Series("", index=table.index)).fillna("").astype(str)
            used = int((pd.to_numeric(table.get("e"), errors="coerce").notna()).sum())
            try:
                d, observed, model, _ = run_diagnosis(table, traj, Params())
            except Exception as exc:                 # a lab with nothing measurable
                print(f"{hidden or 'none':<12} {setup:<22} {seed}: refused ({exc})", flush=True)
                right[hidden][1] += 1
                continue
        best = d.ranked[0] if d.ranked else None
        ok = d.status == expect[hidden]
        if hidden == "restitution":
            # the restitution physics first (viscoelastic_restitution or power_restitution,
            # as the held-out table counts it)
            is_first = bool(best) and best["physics"] == "restitution"
            first += is_first
            ok = ok and is_first
        right[hidden][0] += ok
        right[hidden][1] += 1
        flags = sorted({f for x in fl for f in x.split(";") if f})
        print(f"{hidden or 'none':<12} {setup:<22} {seed}: {d.status:<16} "
              f"{'ok' if ok else 'NO'} {used}/{len(table)} runs with e, "
              f"{len(model.excluded)} left out"
              + (f"; best {best['effect']} dBIC {best['delta_bic']:+.1f} error removed "
                 f"{100 * best['error_removed_frac']:.0f} %" if best else "")
              + (f"; flags {','.join(flags)}" if flags else ""), flush=True)
    own = (time.process_time() - c0) + sum(os.times()[2:4])
    other = max(0.0, busy_cpu_s() - b0 - own)
    n_ok, n = right[None]
    line = f"realistic bounce labs: nothing_missing in {n_ok} of {n} with nothing hidden"
    if right["restitution"][1]:
        line += (f", found with a restitution candidate first in {right['restitution'][0]} "
                 f"of {right['restitution'][1]} with a speed-dependent e")
    print(line + f" ({time.perf_counter() - t0:.0f} s; other processes used {other:.0f} "
          f"CPU s)")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--folders", default=None,
                    help="sample folders (hidden_1,...) instead of the held-out labs")
    ap.add_argument("--seeds", type=int, default=2, help="seeds per strength and set-up")
    ap.add_argument("--setups", default="abc")
    ap.add_argument("--seed0", type=int, default=900, help="the first seed of set-up a")
    ap.add_argument("--effects", default=",".join(STRENGTHS))
    ap.add_argument("--quick", action="store_true", help="the renderer's default strength only")
    ap.add_argument("--strengths", default=None,
                    help="only these strengths, by label, separated by ';' (e.g. "
                         "'k_shape=3;U0=8,L=0.5,w=0.1'; a sitting split in parts)")
    ap.add_argument("--candidates", default=None,
                    help="only these library candidates (e.g. air_jet for the lift's detection "
                         "limit: a status other than nothing_missing is a detection)")
    ap.add_argument("--lift-gains", default=None, help="the lift's gains, e.g. 1,2,3")
    ap.add_argument("--user-effects", default=None,
                    help="Python files of user effects, comma-separated, made candidates as "
                         "kg diagnose --effects does (e.g. bench/jet_rungs.py)")
    ap.add_argument("--each", action="store_true",
                    help="print every ranked candidate's delta BIC, mod- and own- under each "
                         "lab (what it would remove were it named)")
    ap.add_argument("--realistic", type=int, default=0,
                    help="realistic bounce video labs with nothing hidden (instead of the "
                    "held-out labs)")
    ap.add_argument("--realistic-from", type=int, default=0,
                    help="the first realistic lab's index (seed 1400 + index; a sitting "
                    "split in parts draws the same labs)")
    ap.add_argument("--realistic-hidden", default=None,
                    help="restitution: one realistic lab per camera set-up with a "
                    "speed-dependent e")
    ap.add_argument("--heights", default="150,300,500", help="realistic labs' drops (mm)")
    ap.add_argument("--repeats", type=int, default=2, help="realistic labs' drops per height")
    a = ap.parse_args(argv)
    if a.realistic or a.realistic_hidden:
        return _realistic(a)
    return _folders(a) if a.folders else _heldout(a)


if __name__ == "__main__":
    sys.exit(main())
