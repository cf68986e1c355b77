"""The report: structure of report.html, embedded figures, numbers in its tables, missing and
corrupt artifacts. Numbers are checked against the artifacts and the paper's tables."""
from __future__ import annotations

import base64
import json
import shutil
from html.parser import HTMLParser

import cv2
import numpy as np
import pandas as pd
import pytest

from pipelines.cli import main
from pipelines.paper import CALIBRATED, tables
from pipelines.report import SECTIONS, build_report, save_report, write_report
from pipelines.report import _figures as F
from pipelines.report.example import write_example_out

ANCHORS = [a for a, _, _ in SECTIONS]


class Page(HTMLParser):
    """ids, links, image sources, and each table's cells by its data-table slug."""

    def __init__(self, text):
        super().__init__()
        self.ids, self.hrefs, self.imgs, self.tags = set(), [], [], []
        self.tables: dict[str, list[list[str]]] = {}
        self._t = None
        self._cell = None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "a" and "href" in a:
            self.hrefs.append(a["href"])
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag == "table" and "data-table" in a:
            self._t = a["data-table"]
            self.tables[self._t] = []
        if tag == "tr" and self._t:
            self.tables[self._t].append([])
        if tag in ("td", "th") and self._t:
            self._cell = ""

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._t is not None and self._cell is not None:
            self.tables[self._t][-1].append(self._cell)
            self._cell = None
        if tag == "table":
            self._t = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data

    def rows(self, slug) -> list[dict]:
        head, *body = self.tables[slug]
        return [dict(zip(head, r)) for r in body]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = write_example_out(tmp_path_factory.mktemp("ex") / "out", seed=3)
    rep = build_report(out)
    path = save_report(rep)
    return out, path, Page(path.read_text(encoding="utf-8")), rep


@pytest.fixture
def example(built):
    return built[:3]


def test_every_section_present_with_toc_and_print_css(built):
    out, path, page, rep = built
    assert path == out / "report.html"
    for a in ANCHORS:
        assert a in page.ids
        assert f"#{a}" in page.hrefs
    # subsections (per bench test, per calibration step) are in the table of contents too
    for sub in ("bench-bounce", "bench-throw", "step-1_slope_csf", "step-5_pile_ccd",
                "verification-trajectories", "diagnosis-ledger"):
        assert sub in page.ids and f"#{sub}" in page.hrefs
    assert [s.status for s in rep.sections] == ["ok"] * len(SECTIONS)
    assert rep.problems == []
    text = path.read_text()
    assert "@media print" in text and "@page" in text


def test_figures_are_embedded_pngs_and_nothing_is_external(example):
    out, path, page = example
    # every overlay (2 conditions per test, pile has one), 3 sweep fits, the contours,
    # throw trajectories, bounce series, parameters, parity, residuals, ledger
    assert len(list((out / "overlays").glob("*.png"))) == 7
    assert len(page.imgs) == 7 + 3 + 1 + 2 + 1 + 2 + 1
    for src in page.imgs:
        assert src.startswith("data:image/png;base64,")
        img = cv2.imdecode(np.frombuffer(base64.b64decode(src.split(",", 1)[1]), np.uint8),
                           cv2.IMREAD_COLOR)
        assert img is not None and img.shape[0] > 50 and img.shape[1] > 50
    for tag, a in page.tags:
        assert tag not in ("script", "link", "iframe")
        for k in ("src", "href"):
            v = a.get(k, "")
            assert not v.startswith(("http:", "https:", "//", "file:")), (tag, a)
    # the only relative links are the CSV tables written beside the report
    rel = [h for h in page.hrefs if not h.startswith("#")]
    assert rel and all(h.startswith("report_tables/") and (out / h).is_file() for h in rel)


def test_calibration_tables_carry_the_paper_numbers(example):
    out, _, page = example
    t = tables()
    par = pd.read_csv(out / "report_tables" / "parameters.csv").set_index("parameter")
    # the sweeps invert the bench values as the paper: 22.40 deg -> 0.372 (Eq. 2),
    # 99.8 mm -> 0.656 (Eq. 4), 76.7 mm -> 0.523 (Eq. 5); the stacking set is Table 8's optimum
    for n, v in CALIBRATED.items():
        assert par.loc[n, "value"] == pytest.approx(v, abs=1.5e-3), n
    truth = json.loads((out / "truth_params.json").read_text())["parameters"]
    for n in CALIBRATED:
        assert par.loc[n, "truth"] == pytest.approx(truth[n])
        assert par.loc[n, "value_minus_truth"] == pytest.approx(par.loc[n, "value"] - truth[n])
    html_par = {r["parameter"]: r for r in page.rows("parameters")}
    assert html_par["stalk_steel_cr"]["value"] == "0.6569"
    # Table 8 in the ANOVA table, HTML and CSV
    an = pd.read_csv(out / "report_tables" / "step-5-pile-ccd-anova.csv").set_index("source")
    assert an.loc["model", "sum_sq"] == 217.82 and an.loc["lack_of_fit", "F"] == 2.41
    assert an.loc["residual", "df"] == 13
    html_an = {r["source"]: r for r in page.rows("step-5-pile-ccd-anova")}
    assert html_an["pure_error"]["sum_sq"] == "4.41" and html_an["X1"]["p"] == "0.0012"
    # Eq. 4's coefficients as fitted from Table 3
    co = {r["term"]: float(r["coefficient"]) for r in page.rows("step-2-bounce-steel-cr-coefficients")}
    eq4 = t["bounce_stalk_steel"]["eq4"]
    assert co["x^2"] == pytest.approx(eq4["a"], rel=1e-3)
    assert co["x"] == pytest.approx(eq4["b"], rel=1e-3)
    # the CCD design of Table 7 (23 runs, rel errors as printed)
    des = pd.read_csv(out / "report_tables" / "step-5-pile-ccd-design.csv")
    assert len(des) == 23
    assert des["rel_error_pct"].tolist() == t["stacking_test"]["ccd_rel_error_pct"]


def test_verification_compare_diagnosis_numbers(example):
    out, _, page = example
    ver = {(r["test"], r["condition"]): r for r in page.rows("verification")}
    r = ver[("throw", "rpm=400")]
    assert (r["bench"], r["simulation"], r["rel_error_pct"]) == ("603.2", "624.1", "3.46")
    # Table 9's error follows from its distances: recomputed beside it
    assert r["recomputed_pct"] == "3.458"
    csv = pd.read_csv(out / "report_tables" / "verification.csv")
    src = pd.read_csv(out / "verification.csv")
    np.testing.assert_allclose(csv["bench"], src["bench"])
    np.testing.assert_allclose(csv["recomputed_pct"],
                               100 * (src["simulation"] - src["bench"]).abs() / src["bench"])
    cmp = pd.read_csv(out / "compare.csv")
    hc = page.rows("compare")
    assert len(hc) == len(cmp)
    assert sum(r["flag"] == "yes" for r in hc) == int(cmp["flag"].sum())
    rk = page.rows("diagnosis-ranked")
    assert rk[0]["effect"] == "quadratic_drag" and rk[0]["removed_pct"] == "85.81"
    led = pd.read_csv(out / "report_tables" / "ledger-versions.csv")
    src = pd.read_csv(out / "ledger.csv")
    assert list(led["version"]) == ["v0", "v1", "v2"]
    np.testing.assert_allclose(led["mean_error_pct"],
                               100 * src.groupby("version")["error"].mean().to_numpy())


def test_lab_summary_counts_runs_flags_and_failures(example):
    out, _, page = example
    m = pd.read_csv(out / "measurements.csv")
    rows = {(r["test"], r["condition"]): r for r in page.rows("lab-runs-per-condition")}
    assert sum(int(r["runs"]) for r in rows.values()) == len(m)
    assert rows[("bounce", "surface=steel;release_height_mm=350")]["flagged"] == "1"
    assert rows[("throw", "rpm=500")]["runs"] == "2"
    flagged = {r["run_id"] for r in page.rows("lab-flagged-runs")}
    assert flagged == set(m.loc[m["flags"].notna(), "run_id"])
    assert page.rows("lab-failures")[0]["run_id"] == "throw_700_r3"
    # the measured table per bench test is summary.csv's rows
    s = pd.read_csv(out / "summary.csv")
    b = pd.read_csv(out / "report_tables" / "bench-throw-summary.csv")
    st = s[(s["test"] == "throw") & (s["quantity"] == "distance_mm")].set_index("rpm")
    b = b.set_index("rpm")
    assert sorted(b.index) == [400, 500, 600, 700]
    np.testing.assert_allclose(b["distance_mm mean"], st.loc[b.index, "mean"])
    np.testing.assert_allclose(b["distance_mm std"], st.loc[b.index, "std"])
    assert (b["distance_mm n"] == st.loc[b.index, "n"]).all()


def test_missing_artifacts_are_named_and_the_rest_renders(tmp_path, no_figures):
    out = write_example_out(tmp_path / "lab_only", parts=("lab",))
    rep = build_report(out)
    status = {s.anchor: s.status for s in rep.sections}
    assert status["lab"] == "ok" and status["bench"] == "ok"
    for a in ("calibration", "parameters", "comparison", "diagnosis", "provenance"):
        assert status[a] == "missing", a
    html = rep.html
    assert "calibration.json" in html and "kg calibrate" in html and "compare.csv" in html
    # trajectories.csv without simulated throws still renders
    assert status["verification"] == "partial"
    # an empty folder: every section missing, a report anyway
    empty = tmp_path / "empty"
    empty.mkdir()
    path = write_report(empty)
    page = Page(path.read_text())
    assert all(a in page.ids for a in ANCHORS)
    assert path.read_text().count("Not in this folder") == len(SECTIONS)
    # summary.csv absent: the bench table is computed from measurements.csv
    (out / "summary.csv").unlink()
    rep = build_report(out)
    assert "computed from measurements.csv" in rep.html
    t = rep.tables["bench-bounce-summary"]
    m = pd.read_csv(out / "measurements.csv")
    sel = m[(m["surface"] == "stalk") & (m["release_height_mm"] == 400)]["H1_mm"]
    row = t[(t["surface"] == "stalk") & (t["release_height_mm"] == 400)]
    assert row["H1_mm mean"].item() == pytest.approx(sel.mean())
    assert row["H1_mm std"].item() == pytest.approx(sel.std(ddof=1))
    assert row["H1_mm n"].item() == 3
    # the flagged run is left out of the computed table
    assert t[(t["surface"] == "steel") & (t["release_height_mm"] == 350)]["e n"].item() == 2


def test_corrupt_files_give_a_message_naming_them(tmp_path, no_figures):
    out = write_example_out(tmp_path / "bad")
    (out / "steps/2_bounce_steel_cr/fit.json").write_text('{"parameter": "stalk_steel_cr", ')
    (out / "overlays/pile_r1.png").write_bytes(b"not a png at all")
    pd.DataFrame({"quantity": ["x"]}).to_csv(out / "trends.csv", index=False)
    (out / "calibration.json").write_text(json.dumps({"parameters": {"a": {
        "value": 1, "interval": 3}}, "steps": []}))
    (out / "provenance.json").write_text("[1, 2]")
    rep = build_report(out)
    probs = "\n".join(rep.problems)
    assert "steps/2_bounce_steel_cr/fit.json: not valid JSON" in probs
    assert "overlays/pile_r1.png: not a readable image" in probs
    assert "trends.csv: missing column(s) 'statement'" in probs
    assert "calibration.json: parameter 'a': 'interval' must be [low, high]" in probs
    assert "provenance.json: expected a JSON object" in probs
    status = {s.anchor: s.status for s in rep.sections}
    assert status["parameters"] == "error" and status["provenance"] == "error"
    assert status["calibration"] == "partial" and status["comparison"] == "partial"
    # everything else of those sections is still there
    assert "step-3-bounce-stalk-cr-design" in rep.tables and "compare" in rep.tables
    assert "Could not read <code>steps/2_bounce_steel_cr/fit.json</code>" in rep.html
    # no section crashed on a bug of ours
    assert "kgcal bug" not in rep.html


def test_extra_columns_are_tolerated(tmp_path, no_figures):
    out = write_example_out(tmp_path / "extra", parts=("lab", "compare"))
    m = pd.read_csv(out / "measurements.csv").assign(operator="A", t_apex_s=0.1)
    # kg measure keeps a run it could not measure as a row flagged 'failed' with its reason
    m = pd.concat([m, pd.DataFrame([{"run_id": "bounce_x", "test": "bounce", "source": "lab",
                                     "surface": "steel", "release_height_mm": 300,
                                     "flags": "failed", "failure": "no frame rate"},
                                    {"run_id": "<img src=http://x/a.png>", "test": "pile",
                                     "source": "lab", "angle_deg": 26.0, "flags": "odd"}])])
    m.to_csv(out / "measurements.csv", index=False)
    (out / "failures.csv").unlink()
    c = pd.read_csv(out / "compare.csv").assign(z=1.0, rpm=np.nan)
    c.to_csv(out / "compare.csv", index=False)
    # summary.csv as kg measure writes it: one 'condition' column
    s = pd.read_csv(out / "summary.csv")
    s["condition"] = [", ".join(f"{k}={int(r[k]) if isinstance(r[k], float) else r[k]}"
                                for k in ("surface", "release_height_mm") if pd.notna(r[k]))
                      or "all" for _, r in s.iterrows()]
    s.drop(columns=["surface", "release_height_mm", "orientation", "rpm"]).assign(
        sem=0.1).to_csv(out / "summary.csv", index=False)
    rep = build_report(out)
    assert rep.problems == []
    assert {s.anchor: s.status for s in rep.sections}["comparison"] == "ok"
    runs = rep.tables["lab-runs-per-condition"].set_index("condition")
    assert runs.loc["surface=steel;release_height_mm=300", ["runs", "flagged", "failed"]] \
        .tolist() == [4, 0, 1]
    # text from the files is escaped: no markup of theirs reaches the page
    assert "<img src=http" not in rep.html and "&lt;img src=http://x/a.png&gt;" in rep.html
    assert rep.tables["lab-failures"].to_dict("records") == [
        {"run_id": "bounce_x", "message": "no frame rate"}]
    b = rep.tables["bench-bounce-summary"].set_index("condition")
    ref = s[(s["test"] == "bounce") & (s["quantity"] == "H1_mm")].set_index("condition")
    assert len(b) == 6
    np.testing.assert_allclose(b["H1_mm mean"], ref.loc[b.index, "mean"])
    assert "H1_mm sem" in b.columns


def test_cli_report(tmp_path, no_figures, capsys):
    out = write_example_out(tmp_path / "cli", parts=("lab", "diagnose"))
    assert main(["report", str(out)]) == 0
    o = capsys.readouterr()
    assert str(out / "report.html") in o.out
    assert "section 'Calibration steps' left out" in o.err
    assert (out / "report.html").is_file()
    assert (out / "report_tables" / "diagnosis-ranked.csv").is_file()
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "no such folder" in capsys.readouterr().err
    # a rerun replaces the tables of sections that are gone
    shutil.rmtree(out / "overlays")
    (out / "diagnosis.json").unlink()
    (out / "ledger.csv").unlink()
    assert main(["report", str(out)]) == 0
    assert not (out / "report_tables" / "diagnosis-ranked.csv").exists()


@pytest.mark.parametrize("term,exps", [
    ("Intercept", (0, 0, 0)), ("X1", (1, 0, 0)), ("X1X2", (1, 1, 0)), ("X1:X3", (1, 0, 1)),
    ("X2^2", (0, 2, 0)), ("I(X3 ** 2)", (0, 0, 2)), ("csf:crf", (1, 1, 0)),
    ("crf^2", (0, 2, 0)), ("steel_crf", (0, 0, 1)), ("X4", None), ("foo", None)])
def test_parse_term(term, exps):
    names = ["X1", "X2", "X3"] if "X" in term or term in ("Intercept", "foo") else \
        ["csf", "crf", "steel_crf"]
    assert F.parse_term(term, names) == exps


def test_polynomial_reproduces_the_ccd_fit(example):
    """The contours are drawn from the coefficients: evaluated at Table 7's runs they give the
    fit whose R^2 is the paper's 0.9518 (Table 8: 1 - 11.04 / 228.85)."""
    out, _, _ = example
    fit = json.loads((out / "steps/5_pile_ccd/fit.json").read_text())
    des = pd.read_csv(out / "steps/5_pile_ccd/design.csv")
    f = F.polynomial(fit["coefficients"], fit["factors"])
    # statsmodels-style names of the same coefficients give the same surface
    rename = {"X1X2": "stalk_stalk_csf:stalk_stalk_crf", "X1^2": "I(stalk_stalk_csf ** 2)",
              "intercept": "Intercept"}
    g = F.polynomial({rename.get(k, k): v for k, v in fit["coefficients"].items()},
                     fit["factors"])
    x = [des[n].to_numpy() for n in fit["factors"]]
    y = des["rel_error_pct"].to_numpy()
    pred = f(*x)
    np.testing.assert_allclose(g(*x), pred)
    r2 = 1 - np.sum((y - pred) ** 2) / np.sum((y - y.mean()) ** 2)
    assert r2 == pytest.approx(1 - 11.04 / 228.85, abs=1e-3)
    # its minimum over the CCD bounds is near the paper's optimum (0.393, 0.072, 0.144)
    from scipy.optimize import minimize
    b = [tuple(fit["bounds"][n]) for n in fit["factors"]]
    res = minimize(lambda v: float(f(*v)), [0.4, 0.07, 0.15], bounds=b)
    np.testing.assert_allclose(res.x, [0.393, 0.072, 0.144], atol=0.004)


def test_axis_labels_carry_units():
    des = pd.DataFrame({"stalk_steel_cr": [0.4, 0.5, 0.6], "H1_mm": [44.0, 60.0, 86.0]})
    fig = F.fit_figure(des, "stalk_steel_cr", "H1_mm", lambda x: 300 * x ** 2 - 100 * x + 40,
                       measured=70.0, inverted=0.55, inverted_u=0.01)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "stalk steel cr (–)" and ax.get_ylabel() == "H1 (mm)"
    traj = pd.DataFrame({"run_id": ["a"] * 3, "source": "lab", "rpm": 400, "t_s": [0, .1, .2],
                         "x_mm": [0, 100, 200], "y_mm": [0, -5, -20]})
    ax = F.trajectory_figure(traj, "rpm", "y_mm").axes[0]
    assert ax.get_xlabel().endswith("(mm)") and ax.get_ylabel().endswith("(mm)")
    assert F.label("launch_speed_mps") == "launch speed (m/s)"
    assert F.label("rel_error_pct") == "rel error (%)"
    assert F.label("t_s", "time") == "time (s)"


def _calibrate_layout(out):
    """A folder as kg calibrate writes it: calibration.json and tables/<idx>_<step>_<kind>.csv,
    here with the paper's Table 3 sweep and Table 7 CCD."""
    t = tables()
    b = t["bounce_stalk_steel"]
    tab = out / "tables"
    tab.mkdir(parents=True)
    x, y = np.array(b["sim_cr_levels"]), np.array(b["sim_bounce_mm"])
    pd.DataFrame({"std_order": range(1, 8), "stalk_steel_cr": x, "repeat": 0, "seed": 1,
                  "H1_mm": y}).to_csv(tab / "2_bounce_steel_runs.csv", index=False)
    c = np.polyfit(x, y, 2)
    r = np.roots(c - [0, 0, 99.8])
    inv = float(r[(r > 0.4) & (r < 0.7)][0])
    pd.DataFrame([{"parameter": "stalk_steel_cr", "observable": "H1_mm", "c2": c[0],
                   "c1": c[1], "c0": c[2], "r2": 0.9966, "residual_std": 2.1, "n": 7,
                   "lab_mean": 99.8, "lab_u": 0.7, "value": inv, "u": 0.005}]).to_csv(
        tab / "2_bounce_steel_fit.csv", index=False)
    conf = [{"step": "bounce_steel", "test": "bounce", "observable": "H1_mm",
             "condition": f"release_height_mm={h};surface=steel", "sim_mean": s, "sim_std": 0.5,
             "n_sim": 3, "lab_mean": m, "lab_u": 0.7, "rel_error_pct": e}
            for h, s, m, e in zip(b["bench_release_mm"], b["sim_bounce_at_calibrated_mm"],
                                  b["bench_bounce_mm"], b["sim_rel_error_pct"])]
    pd.DataFrame(conf).to_csv(tab / "2_bounce_steel_confirm.csv", index=False)
    s = t["stacking_test"]
    names = ["stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf"]
    lv = s["ccd_levels"]
    coded = np.array(s["ccd_runs_coded"])
    ccd = pd.DataFrame({n: lv[k][2] + coded[:, j] * (lv[k][3] - lv[k][2])
                        for j, (n, k) in enumerate(zip(names, ("X1", "X2", "X3")))})
    ccd["rel_error_pct"] = s["ccd_rel_error_pct"]
    ccd.to_csv(tab / "4_stacking_ccd.csv", index=False)
    # rsm's labels (factor names joined by ':', '^2'), fitted here by least squares
    a1, a2, a3 = (ccd[n].to_numpy() for n in names)
    X = np.column_stack([np.ones_like(a1), a1, a2, a3, a1 * a2, a1 * a3, a2 * a3, a1 ** 2,
                         a2 ** 2, a3 ** 2])
    beta = np.linalg.lstsq(X, ccd["rel_error_pct"].to_numpy(), rcond=None)[0]
    terms = ["Intercept", *names, f"{names[0]}:{names[1]}", f"{names[0]}:{names[2]}",
             f"{names[1]}:{names[2]}", *[f"{n}^2" for n in names]]
    pd.DataFrame({"term": terms, "coded": np.nan, "actual": beta}).to_csv(
        tab / "4_stacking_coefficients.csv", index=False)
    pd.DataFrame({"factor": names, "coded": [-0.23, 0.12, -0.14],
                  "actual": [0.393, 0.072, 0.144], "predicted_rel_error_pct": 3.6}).to_csv(
        tab / "4_stacking_optimum.csv", index=False)
    pd.DataFrame({"run": [1], "x": [2.0]}).to_csv(tab / "identifiability.csv", index=False)
    params = {n: {"value": v, "uncertainty": 0.01, "pinned_by_data": True,
                  "interval": [v - 0.02, v + 0.02], "source": "sequential"}
              for n, v in CALIBRATED.items()}
    (out / "calibration.json").write_text(json.dumps({
        "method": "sequential", "parameters": params, "n_simulations": 57,
        "warnings": ["identifiability (stacking): one pile angle cannot separate three"],
        "confirmation": conf,
        "provenance": {"campaign": "paper", "base_seed": 1, "run_time_s": 5.9},
        "other_calibrators": {"joint": {"parameters": {n: {"value": v + 0.001,
                                                           "uncertainty": 0.02}
                                                       for n, v in CALIBRATED.items()},
                                        "n_simulations": 31}}}))
    return inv


def test_calibrate_tables_layout(tmp_path):
    out = tmp_path / "cal"
    inv = _calibrate_layout(out)
    assert inv == pytest.approx(0.656, abs=1e-3)   # Table 3 and Eq. 4 invert 99.8 mm to 0.656
    rep = build_report(out)
    st = {s.anchor: s for s in rep.sections}
    assert st["calibration"].status == "ok" and rep.problems == []
    page = Page(rep.html)
    assert "step-2_bounce_steel" in page.ids and "step-4_stacking" in page.ids
    # sweep: the fit figure with the inversion, the equation from c2, c1, c0
    assert "inversion at the bench value" in rep.html and "H1_mm = 338.81·x^2" in rep.html
    fit = {r["term"]: r for r in page.rows("step-4-stacking-coefficients")}
    assert float(fit["stalk_stalk_csf:stalk_stalk_crf"]["coefficient"]) == pytest.approx(
        beta_check(out), rel=1e-3)
    assert "response-surface contours" in rep.html
    opt = {r["parameter"]: r["optimum"] for r in page.rows("step-4-stacking-optimum")}
    assert opt == {"stalk_stalk_csf": "0.393", "stalk_stalk_crf": "0.072",
                   "stalk_steel_crf": "0.144"}
    # the confirmation runs stand in for verification.csv: Table 4's bounce heights
    ver = rep.tables["verification"]
    np.testing.assert_allclose(ver["bench"], [83.8, 99.8, 112.7])
    np.testing.assert_allclose(ver["simulation"], [80.85, 97.88, 110.41])
    assert st["verification"].status == "partial"          # no trajectories.csv
    oc = rep.tables["parameters-other-calibrators"].set_index("parameter")
    assert oc.loc["n_simulations", "joint_value"] == 31
    assert oc.loc["stalk_stalk_crf", "joint_value"] == pytest.approx(0.073)
    assert "one pile angle cannot separate three" in rep.html
    assert rep.tables["calibration-provenance"].set_index("item").loc["base_seed",
                                                                       "value"] == "1"
    assert "calibration-identifiability" in rep.tables


def beta_check(out):
    """The X1X2 coefficient of the quadratic written to 4_stacking_coefficients.csv."""
    c = pd.read_csv(out / "tables" / "4_stacking_coefficients.csv").set_index("term")
    return c.loc["stalk_stalk_csf:stalk_stalk_crf", "actual"]


@pytest.mark.parametrize("variant", ["garbage", "wrong_shape", "header_only"])
def test_no_section_crashes_on_malformed_artifacts(tmp_path, no_figures, variant):
    """Every artifact of the folder malformed at once: each section says which file is wrong
    (or that it holds nothing), none fails with a traceback."""
    out = write_example_out(tmp_path / variant)
    files = [p for p in out.rglob("*") if p.suffix in (".csv", ".json")]
    for p in files:
        if variant == "garbage":
            p.write_bytes(b"\x00\x01garbage,,\n\"unclosed")
        elif variant == "wrong_shape":
            p.write_text('{"parameters": {"a": {"value": "zz"}}, "ranked": 3, "steps": [1]}'
                         if p.suffix == ".json" else "a,b\n1,2\n")
        else:
            p.write_text("{}" if p.suffix == ".json" else
                         "run_id,test,quantity,mean,std,n,x_mm,message,bench,simulation,"
                         "measured_mean,predicted,statement,version,error,source,term\n")
    rep = build_report(out)
    assert "kgcal bug" not in rep.html, [p for p in rep.problems if "drawn" in p]
    probs = "\n".join(rep.problems)
    if variant == "garbage":
        for p in files:
            if p.name != "truth_params.json":       # read only beside calibration.json
                assert str(p.relative_to(out)) in probs, p
        assert "measurements.csv: not a readable CSV" in probs
        assert "calibration.json: not valid JSON" in probs
    elif variant == "wrong_shape":
        assert "measurements.csv: missing column(s) 'run_id', 'test'" in probs
        assert "calibration.json: parameter 'a': 'value' must be a number" in probs
        assert "diagnosis.json: 'ranked' must be a list" in probs
    else:
        assert "calibration.json: no 'parameters' object" in probs
        for p in files:
            if p.suffix == ".csv" and p.name not in ("failures.csv", "trends.csv"):
                assert f"{p.relative_to(out)}: no rows" in probs, p
    status = {s.anchor: s.status for s in rep.sections}
    assert all(v != "ok" for k, v in status.items() if k != "provenance"), status


def test_renders_what_pipelines_compare_writes(tmp_path, no_figures):
    """compare.csv and trends.csv straight from pipelines.compare (the throw error made to grow
    with rpm, as a missing drag would): the report states the trend the WLS found."""
    from pipelines.compare import compare, observables_from_measurements

    out = write_example_out(tmp_path / "cmp", parts=("lab",))
    obs = observables_from_measurements(pd.read_csv(out / "measurements.csv"))
    pred = obs[["test", "condition", "quantity"]].copy()
    rpm = obs["condition"].str.extract(r"rpm=(\d+)")[0].astype(float)
    pred["predicted"] = obs["mean"] * (1 + np.where(obs["test"] == "throw",
                                                    0.0004 * (rpm - 300), 0.0))
    pred["predicted_u"] = 0.002 * obs["mean"]
    res = compare(obs, pred)
    res.table.to_csv(out / "compare.csv", index=False)
    res.trends.to_csv(out / "trends.csv", index=False)
    rep = build_report(out)
    assert {s.anchor: s.status for s in rep.sections}["comparison"] == "ok", rep.problems
    shown = rep.tables["compare"]
    assert len(shown) == len(res.table)
    assert int(shown["flag"].sum()) == int(res.table["flag"].sum()) > 0
    sig = res.trends[res.trends["significant"]]
    assert len(sig) and all(st in rep.html for st in sig["statement"].map(
        lambda x: x.replace("&", "&amp;")))
    assert "Parity plot" in rep.html and "against each condition" in rep.html
