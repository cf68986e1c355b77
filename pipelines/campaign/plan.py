"""The identifiability plan of a campaign against one lab, before any run.

Which parameters each observable the lab measured pins, what they pin together, and the
smallest set of the benches' observables that pins all six, from the quick DEM's measured
sensitivities (``pipelines/data/sensitivity_dem_quick.csv``, made by
``bench/sensitivity_prior.py``; the method: ``pipelines.identifiability.plan_identifiability``).

The uncertainty of a lab observable is its mean's (``LabValue.u``) combined with the model
mean's at as many simulated trials as the lab has (the table's trial scatter / sqrt(n)); an
observable the lab did not measure is planned at ``n_trials`` trials with the scatter of the
table and the vision's (``VISION_SD``, from the measured-back accuracy of docs/status.md and
docs/virtual_tests.md).
"""
from __future__ import annotations

import functools
import math
from importlib import resources

import numpy as np
import pandas as pd

from pipelines.identifiability import PlannedObservable, plan_identifiability

from .lab import format_condition, parse_condition

TABLE = "data/sensitivity_dem_quick.csv"
NOISE_CORR = "data/noise_corr_dem_quick.csv"
TILT_PARAMETER = "release_tilt_deg"
# one standard uncertainty of a measured release tilt (deg): pipelines.calibrate.surrogate's
# TILT_SD_DEG (0.47 deg rms over a quick DEM-made lab's 26 drops), repeated here because the
# calibrator imports this module
TILT_SD_DEG = 0.5
# one trial's vision uncertainty per observable (docs/status.md, vision accuracy: slope angle
# 0.014 deg worst; a pile photo's angle 0.89 deg worst; a bounce apex ~1-2 mm at 0.5 mm/px;
# a throw's landing point ~10 mm; launch speed/angle from the first frames)
VISION_SD = {"angle_deg": 0.05, "H1_mm": 2.0, "rebound_spin_deg_s": 30.0,
             "distance_mm": 10.0, "launch_speed_mps": 0.05, "launch_angle_deg": 1.0,
             "funnel_empty_s": 1 / 240, "height_ratio": 0.01,
             # the rolling onset from a video of a marked stalk: rms 0.019 deg (at most
             # 0.034) against the DEM's own onset over a quick DEM-made lab's 14 trials
             "roll_onset_deg": 0.02}
IGNORED_KEYS = ("release_height_mm",)      # the sensitivity scales with it (H1 ~ H0)
# a drop whose measured release tilt the simulation replays (pipelines.lab_bench, orientation
# "lab"): the lab's drop-to-drop scatter is the tilts' and is replayed, so it is not noise;
# what is left per drop is the DEM's scatter at a fixed tilt (the table's noise_sd: zero on
# steel, the unmeasured aim on the stalk row) and the tilt's measurement error (0.5 deg,
# pipelines.calibrate.surrogate.TILT_SD_DEG) times the observable's slope in the tilt: 3.4 mm
# of H1 and 445 deg/s of spin per drop, the GP calibrator's estimate on the steel drops of a
# quick DEM-made lab (kg synth --from-dem --quick, seed 16816)
REPLAYED_TILT_SD = {"H1_mm": 3.4, "rebound_spin_deg_s": 445.0}


def sensitivity_table() -> pd.DataFrame:
    with resources.files("pipelines").joinpath(TABLE).open() as f:
        return pd.read_csv(f, keep_default_na=False)


@functools.lru_cache(maxsize=1)
def noise_correlation() -> dict:
    """{(test, condition): {(observable_a, observable_b): rho}}: how the quick DEM's scatter
    of one trial's observables goes together from one trial to the next at fixed parameters
    (``pipelines/data/noise_corr_dem_quick.csv``, ``bench/sensitivity_prior.py``: on the
    stalk row, where the stalk lands on the crest moves its rebound height and its
    horizontal speed together, rho 0.68 over 16 drops at one tilt); a pair it lacks is
    taken as uncorrelated."""
    out: dict = {}
    with resources.files("pipelines").joinpath(NOISE_CORR).open() as f:
        tab = pd.read_csv(f, keep_default_na=False)
    for r in tab.itertuples():
        rho = float(r.corr) if str(r.corr) != "" else math.nan
        if math.isfinite(rho):
            d = out.setdefault((r.test, r.condition), {})
            d[(r.observable_a, r.observable_b)] = d[(r.observable_b, r.observable_a)] = rho
    return out


@functools.lru_cache(maxsize=1)
def _table_groups() -> tuple:
    """``_groups`` of the packaged table, read once (the calibrator asks per likelihood)."""
    return tuple(_groups(sensitivity_table()))


def _groups(table: pd.DataFrame) -> list[dict]:
    out = []
    for (test, cond, obs), g in table.groupby(["test", "condition", "observable"], sort=True):
        grad = {p: float(v) for p, v in zip(g["parameter"], g["per_unit"])}
        # a row ``parameter = release_tilt_deg``: the observable's rms slope in the release
        # tilt (per degree), which turns the replayed tilt's measurement error into scatter
        tilt = grad.pop(TILT_PARAMETER, None)
        out.append({"test": test, "condition": cond, "observable": obs,
                    "cond": parse_condition(cond), "noise": float(g["noise_sd"].iloc[0]),
                    "gradient": grad, "tilt_slope": tilt,
                    "source": str(g["source"].iloc[0])})
    return out


def _tilt_sd(g) -> float:
    """One replayed drop's error from its tilt's measurement error: the measured slope in
    the tilt times ``TILT_SD_DEG`` where the table has it, else ``REPLAYED_TILT_SD``."""
    if g.get("tilt_slope") is not None and math.isfinite(g["tilt_slope"]):
        return TILT_SD_DEG * abs(g["tilt_slope"])
    return REPLAYED_TILT_SD.get(g["observable"], 0.0)


def _whitened(rows: list[dict], names, nl: int, ns: int, corr: dict, replayed: bool):
    """The bench's sensitivities (observables x parameters) whitened by the covariance of
    its lab-versus-model differences: per observable pair ``rho_ab n_a n_b (1 / nl + 1 / ns)``
    (the DEM's trial scatter ``n``, correlated from one trial to the next as
    ``noise_correlation`` says, over the lab's ``nl`` and the simulated ``ns`` trials) plus,
    on the diagonal, the vision's and the replayed tilt's error over the lab's trials. The
    Fisher information of the bench is then ``Gw^T Gw`` (Bates and Watts 1988, sec. 2.1, for
    correlated errors through the Cholesky factor). None where ``ns`` is 0."""
    if not rows or ns <= 0:
        return None
    k = len(rows)
    n = np.array([r["noise"] for r in rows], float)
    R = np.eye(k)
    for i in range(k):
        for j in range(k):
            if i != j:
                R[i, j] = corr.get((rows[i]["observable"], rows[j]["observable"]), 0.0)
    extra = np.array([VISION_SD.get(r["observable"], 0.0) ** 2
                      + (_tilt_sd(r) ** 2 if replayed else 0.0) for r in rows])
    S = R * np.outer(n, n) * (1.0 / nl + 1.0 / ns) + np.diag(extra / nl)
    S += np.diag(np.maximum(np.diag(S), 1e-24) * 1e-12 + 1e-24)
    L = np.linalg.cholesky(S)
    G = np.array([[r["gradient"].get(p, 0.0) for p in names] for r in rows], float)
    return np.linalg.solve(L, G.reshape(k, len(names)))


def _match(groups, test, obs, cond: dict):
    cand = [g for g in groups if g["test"] == test and g["observable"] == obs]
    for g in cand:
        if all(str(cond.get(k)) == str(v) for k, v in g["cond"].items()
               if k not in IGNORED_KEYS and k in cond):
            return g
    return None


def plan_for_lab(lab, bounds: dict, *, n_trials: int = 3, halfwidth: float = 0.03,
                 table: pd.DataFrame | None = None, replayed_tilts: bool = False):
    """``IdentifiabilityPlan`` of the lab's observables and of every other observable the
    benches give (see the module docstring); ``replayed_tilts``: the bounce simulations
    replay the lab's measured release tilts (``REPLAYED_TILT_SD``)."""
    groups = _groups(sensitivity_table() if table is None else table)
    planned, used = [], set()
    for v in lab.values:
        g = _match(groups, v.test, v.observable, v.conditions)
        if g is None:
            continue
        used.add(id(g))
        scale = 1.0
        if "release_height_mm" in v.conditions and "release_height_mm" in g["cond"]:
            scale = float(v.conditions["release_height_mm"]) / float(g["cond"]["release_height_mm"])
        grad = {p: d * scale for p, d in g["gradient"].items() if p in bounds}
        n = max(v.n, 1)
        if replayed_tilts and v.test == "bounce" and v.observable in REPLAYED_TILT_SD:
            # the lab's mean: instrument, the DEM's scatter at a fixed tilt, the tilt's error;
            # the simulated mean at the same tilts: the DEM's scatter
            sd = math.sqrt(v.u_instr ** 2 + (2 * (g["noise"] * scale) ** 2
                                             + REPLAYED_TILT_SD[v.observable] ** 2) / n)
        elif v.test == "pile" and v.n_piles == 1:
            # photos of one pile: its u lacks the pile-to-pile scatter (the lab's one pile
            # is one draw of it, as is one simulated pile)
            sd = math.sqrt(max(v.u, 0.0) ** 2 + 2 * g["noise"] ** 2)
        else:
            sd = math.sqrt(max(v.u, 0.0) ** 2 + (g["noise"] * scale) ** 2 / n)
        if not sd > 0:
            sd = VISION_SD.get(v.observable, 1e-6)
        planned.append(PlannedObservable(v.test, format_condition(v.conditions), v.observable,
                                         grad, sd, True, g["source"]))
    for g in groups:
        if id(g) in used:
            continue
        sd = math.sqrt((g["noise"] ** 2 + VISION_SD.get(g["observable"], 0.0) ** 2) / n_trials)
        planned.append(PlannedObservable(g["test"], g["condition"], g["observable"],
                                         {p: d for p, d in g["gradient"].items() if p in bounds},
                                         sd, False, g["source"]))
    return plan_identifiability(planned, bounds, halfwidth=halfwidth,
                                source=f"pipelines/{TABLE} (quick DEM; "
                                       f"bench/sensitivity_prior.py)")


def trials_to_pin(bounds: dict, lab_trials: dict, *, target_sd: float = 0.03 / 1.96,
                  max_sims: int = 1000, replayed_tilts: bool = True,
                  table: pd.DataFrame | None = None, spend_all: bool = False) -> dict:
    """The fewest virtual trials, bench by bench, for which every parameter's posterior sd is
    at most ``target_sd`` (default: a 95 % half-width of 0.03) with the lab's trial counts
    ``lab_trials`` ({(test, condition): n}, the table's condition strings), by greedy
    allocation (one more trial where it leaves the fewest parameters above the target, then
    the least excess over it, then the lowest worst sd/target; ``spend_all``: on to
    ``max_sims`` once every parameter is at the target)

    A lower bound on what a surrogate needs: each bench's simulated mean is taken as known to
    its run-to-run scatter over its trials (a surrogate must also learn how the observables
    change, which costs more runs). Per observable ``sd^2 = (noise_lab^2 + vision^2) / n_lab +
    noise^2 / n_sim``, ``noise_lab`` the DEM's scatter plus the replayed tilt's error
    (``REPLAYED_TILT_SD``) for a bounce. Returns {"sims": {(test, condition): n}, "total": n,
    "sd": {parameter: sd}, "reached": bool}."""
    from pipelines.identifiability import _box_prior_sd, _posterior

    names = tuple(bounds)
    groups = _groups(sensitivity_table() if table is None else table)
    benches = sorted({(g["test"], g["condition"]) for g in groups
                      if (g["test"], g["condition"]) in lab_trials})
    rows = {b: [g for g in groups if (g["test"], g["condition"]) == b] for b in benches}
    p0 = _box_prior_sd(bounds, names)

    corr = noise_correlation()

    def sds(nsim):
        Gw = [_whitened(rows[b], names, max(int(lab_trials[b]), 1), nsim[b],
                        corr.get(b, {}), replayed_tilts and b[0] == "bounce") for b in benches]
        Gw = [g for g in Gw if g is not None]
        G = np.vstack(Gw) if Gw else np.zeros((0, len(names)))
        C, _ = _posterior(G, np.ones(len(G)), p0)
        return np.sqrt(np.diag(C))

    def objective(sd):
        # first as few parameters above the target as can be, then the least excess over
        # it, then the worst ratio: a parameter the lab's own trials hold above the target
        # (the six piles' stalk-stalk static friction) does not take every trial from one
        # that more trials would pin
        r = sd / target_sd
        above = r > 1.0 + 1e-12
        return (int(above.sum()), round(float(np.sum(np.where(above, r * r, 0.0))), 12),
                round(float(r.max()), 12))

    nsim = {b: 1 for b in benches}
    while True:
        cur = objective(sds(nsim))
        if (cur[0] == 0 and not spend_all) or sum(nsim.values()) >= max_sims:
            break
        best = None
        for b in benches:
            o = objective(sds({**nsim, b: nsim[b] + 1}))
            if best is None or o < best[0]:
                best = (o, b)
        if not best[0] < cur:               # no bench helps any more: the lab's trials limit
            break
        nsim[best[1]] += 1
    cur = sds(nsim)
    return {"sims": nsim, "total": int(sum(nsim.values())),
            "sd": {p: float(v) for p, v in zip(names, cur)},
            "reached": bool(np.all(cur <= target_sd + 1e-12))}


def trial_scatter(test: str, observable: str, conditions: dict) -> float:
    """The quick DEM's run-to-run scatter of one trial of ``observable`` at ``conditions``
    (the table's ``noise_sd``, scaled with the release height like the sensitivities), 0
    where the table has no row."""
    g = _match(_table_groups(), test, observable, conditions)
    if g is None:
        return 0.0
    scale = 1.0
    if "release_height_mm" in conditions and "release_height_mm" in g["cond"]:
        scale = float(conditions["release_height_mm"]) / float(g["cond"]["release_height_mm"])
    return float(g["noise"]) * scale


def trial_correlation(test: str, observable_a: str, observable_b: str,
                      conditions: dict) -> float:
    """The correlation of the quick DEM's trial scatter of two observables of one trial at
    ``conditions`` (``noise_correlation``), 0 where the table has no such pair."""
    g = _match(_table_groups(), test, observable_a, conditions)
    if g is None:
        return 0.0
    return float(noise_correlation().get((g["test"], g["condition"]), {})
                 .get((observable_a, observable_b), 0.0))


# The rolling-onset bench (test ``roll``: kgsim.experiments.roll, measured by
# kgvision.measure.roll): one free stalk across the tilting plate, on steel and on two stalk
# rails. kgsim's rolling friction is the constant directional torque ``tau = mu_r R* F_n``
# against the rolling direction (``kgsim.contact.rolling.cdt_torque``, EDEM "type A" /
# LIGGGHTS ``cdt``). A smooth cylinder (radius R) would start to roll at ``tan(theta) = k
# mu_r`` (k = R*/R: 1 on steel, 1/2 on rails), the gradient ``k cos^2(theta)`` rad per unit
# that ``roll_onset_rows`` gives. The multi-sphere stalk is a four-lobed body that tips over
# a lobe: the quick DEM gives ``tan(theta) = 0.427 + 0.543 mu_r`` on steel and ``0.439 + 0.274
# mu_r`` on the rails (docs/virtual_tests.md, "Rolling onset"), and the sensitivity table
# holds the DEM's measured rows (``bench/sensitivity_prior.py``: 26.0 deg per unit on steel,
# 13.2 on the rails, scatter 0.005 and 0.48 deg per trial). ``roll_onset_rows`` stays as the
# analytic cylinder's planning rows, labelled so (source "analytic: ..."), for comparison.
ROLL_BENCHES = (("surface=steel", "stalk_steel_crf", 1.0), ("surface=stalk", "stalk_stalk_crf", 0.5))
ROLL_ONSET_SD_DEG = 0.3


def roll_onset_rows(bounds: dict, at: dict | None = None,
                    scatter_deg: float = ROLL_ONSET_SD_DEG) -> pd.DataFrame:
    """Sensitivity-table rows (``sensitivity_table``'s columns) of the planned rolling-onset
    benches (``ROLL_BENCHES``, test ``roll``, observable ``roll_onset_deg``), the gradient
    ``k cos^2(atan(k mu_r))`` in deg per unit at ``at`` (default: each box's middle)."""
    rows = []
    for cond, par, k in ROLL_BENCHES:
        if par not in bounds:
            continue
        mu = float(at[par]) if at and par in at else 0.5 * sum(bounds[par])
        g = math.degrees(k * math.cos(math.atan(k * mu)) ** 2)
        for p in bounds:
            rows.append({"test": "roll", "condition": cond, "observable": "roll_onset_deg",
                         "parameter": p, "per_unit": g if p == par else 0.0,
                         "noise_sd": float(scatter_deg), "n_runs": 0,
                         "source": "analytic: CDT rolling onset tan(theta) = k mu_r "
                                   "(kgsim.contact.rolling.cdt_torque; pipelines.campaign.plan)"})
    return pd.DataFrame(rows)


def pinning_report(bounds: dict, lab_trials: dict, budgets=(100, 400), *,
                   halfwidth: float = 0.03, interval: float = 0.15,
                   table: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per parameter and virtual-trial budget: the linearised posterior sd
    (``trials_to_pin``'s greedy allocation, capped at the budget), whether the 95 %
    half-width is at most ``halfwidth`` and the 95 % interval at most ``interval`` wide, the
    chance that the estimate lands within ``halfwidth`` of the truth (``2 Phi(halfwidth / sd)
    - 1``, the posterior taken as Gaussian and unbiased), and the observable that pins it most:
    the one whose removal widens the parameter's sd most (``sd_without``; a share of the
    Fisher information's diagonal would credit an observable whose information another
    parameter's direction takes up, e.g. the slope angle's small stalk-steel rolling
    friction term beside its static friction)."""
    from scipy.stats import norm

    from pipelines.identifiability import _box_prior_sd, _posterior

    names = tuple(bounds)
    tab = sensitivity_table() if table is None else table
    groups = _groups(tab)
    rows = []
    for budget in budgets:
        r = trials_to_pin(bounds, lab_trials, target_sd=halfwidth / 1.96,
                          max_sims=int(budget), table=tab, spend_all=True)
        corr = noise_correlation()
        benches = sorted({(g["test"], g["condition"]) for g in groups
                          if (g["test"], g["condition"]) in lab_trials})
        brow = {b: [g for g in groups if (g["test"], g["condition"]) == b] for b in benches}
        p0 = _box_prior_sd(bounds, names)

        def info(drop=None):
            """The posterior covariance of every bench's whitened sensitivities, without
            the observable ``drop`` (a (bench, index) pair)."""
            Gw = []
            for b in benches:
                rr = [g for i, g in enumerate(brow[b]) if (b, i) != drop]
                w = _whitened(rr, names, max(int(lab_trials[b]), 1), r["sims"].get(b, 0),
                              corr.get(b, {}), b[0] == "bounce")
                if w is not None:
                    Gw.append(w)
            G = np.vstack(Gw) if Gw else np.zeros((0, len(names)))
            return _posterior(G, np.ones(len(G)), p0)[0]

        C = info()
        label, drops = [], []
        for b in benches:
            if not r["sims"].get(b, 0):
                continue
            for i, g in enumerate(brow[b]):
                label.append(f"{g['test']}[{g['condition']}] {g['observable']}"
                             if g["condition"] else f"{g['test']} {g['observable']}")
                drops.append((b, i))
        without = np.array([np.sqrt(np.diag(info(d))) for d in drops]).reshape(
            len(drops), len(names))
        G = without
        for j, p in enumerate(names):
            s = float(np.sqrt(C[j, j]))
            top = int(np.argmax(without[:, j])) if len(G) else -1
            rows.append({"budget": int(budget), "simulations": r["total"], "parameter": p,
                         "sd": s, "pinned_halfwidth": bool(1.96 * s <= halfwidth),
                         "interval_ok": bool(3.92 * s <= interval),
                         "p_within": float(2 * norm.cdf(halfwidth / s) - 1),
                         "pinned_most_by": label[top] if top >= 0 else "",
                         "sd_without": float(without[top, j]) if top >= 0 else math.nan})
    return pd.DataFrame(rows)


def lab_trial_counts(lab, table: pd.DataFrame | None = None) -> dict:
    """``{(test, condition): trials}`` of the lab, in the sensitivity table's bench names
    (``pinning_report``'s ``lab_trials``): per bench the largest trial count of the lab's
    values that match it (a pile's ``n`` counts its piles, not its photos)."""
    groups = _groups(sensitivity_table() if table is None else table)
    out: dict = {}
    for v in lab.values:
        g = _match(groups, v.test, v.observable, v.conditions)
        if g is None:
            continue
        b = (g["test"], g["condition"])
        out[b] = max(out.get(b, 0), int(v.n))
    return out


def pinning_lines(report: pd.DataFrame) -> list[str]:
    """``pinning_report``'s rows as the lines ``kg calibrate`` prints before any run."""
    out = []
    for budget, g in report.groupby("budget", sort=True):
        parts = [f"{r.parameter} sd {r.sd:.3f} ({r.pinned_most_by})" for r in g.itertuples()]
        out.append(f"at {budget} virtual trials: " + "; ".join(parts))
        open_ = [r.parameter for r in g.itertuples() if not r.pinned_halfwidth]
        if open_:
            out.append(f"  a 95 % half-width of 0.03 is out of reach at {budget} for "
                       + ", ".join(open_))
    return out
