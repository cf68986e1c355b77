"""kg export / kg import: the files' content against the calibration and kgsim, the round trip,
and clear errors for bad input. No LIGGGHTS needed (bench/export_check.py runs the decks).

The fixture ``calibration.json`` is what ``kg demo --tiny`` wrote for the sample DEM lab
(two parameters pinned by the data, four left at their start values)."""
from __future__ import annotations

import ast
import csv
import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pipelines.cli import main
from pipelines.export import import_set, read_calibration
from pipelines.paper import PARAMETER_NAMES

FIXTURE = Path(__file__).with_name("calibration.json")
SHA = hashlib.sha256(FIXTURE.read_bytes()).hexdigest()
CAL = json.loads(FIXTURE.read_text())["parameters"]


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp")
    for t in ("liggghts", "yade", "edem"):
        assert main(["export", str(FIXTURE), "--to", t, "-o", str(d / t)]) == 0
    return d


def _numbers(line: str) -> list[float]:
    return [float(x) for x in line.split()[6:]]


def test_every_file_names_the_calibration_and_the_unpinned(out):
    files = [p for p in out.rglob("*") if p.is_file() and p.suffix != ".stl"]
    assert len(files) == 39 + 1 + 7          # LIGGGHTS 39 (+5 STL meshes), Yade 1, EDEM 7
    unpinned = [n for n in PARAMETER_NAMES if not CAL[n]["pinned_by_data"]]
    assert unpinned == ["stalk_stalk_cr", "stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf"]
    for p in files:
        text = p.read_text()
        assert f"sha256 {SHA}" in text, p
        m = re.search(r"not pinned down by the data.*?: (.*)", text)
        assert m and m.group(1).split(", ") == unpinned, p
        # every parameter with its value, unit and uncertainty
        for n in PARAMETER_NAMES:
            row = re.search(rf"^\W*{n}\s+(\S+)\s+-\s+(\S+)", text, re.M)
            assert row, (p, n)
            assert float(row.group(1)) == pytest.approx(CAL[n]["value"], rel=1e-3)
            u = CAL[n]["uncertainty"]
            assert row.group(2) == ("unknown" if u is None else f"{u:.3g}")
        assert "units: SI (m, kg, s, Pa)" in text


def test_liggghts_material_block_matches_calibration_and_kgsim(out):
    from kgsim.materials import STALK, STEEL
    text = (out / "liggghts" / "materials.in").read_text()
    lines = {ln.split()[4]: ln for ln in text.splitlines() if "property/global" in ln
             and not ln.startswith("#")}
    E = _numbers(lines["youngsModulus"])
    assert E == [STALK.youngs_modulus, STEEL.youngs_modulus]
    assert E[0] == pytest.approx(2.8006e7) and E[1] == pytest.approx(2.0992e11)
    nu = _numbers(lines["poissonsRatio"])
    assert nu == [0.34, 0.28]
    for prop, k in (("coefficientRestitution", "cr"), ("coefficientFriction", "csf"),
                    ("coefficientRollingFriction", "crf")):
        n, *m = _numbers(lines[prop])
        assert n == 2
        ss, sw = CAL[f"stalk_stalk_{k}"]["value"], CAL[f"stalk_steel_{k}"]["value"]
        assert m == [ss, sw, sw, sw]          # exact: repr round-trips a float
    assert "pair_style gran model hertz tangential history rolling_friction cdt" in text
    assert "hard_particles yes" in text
    deck = (out / "liggghts" / "bounce.in").read_text()
    assert "wall/gran model hertz tangential history rolling_friction cdt primitive type 2 " \
           "zplane 0.0" in deck


def test_templates_match_kgsim_masses_and_inertias(out):
    from kgsim.materials import STALK
    from kgsim.shapes import paper_templates
    kg = paper_templates()
    lig = (out / "liggghts" / "templates.in").read_text()
    fixes = re.findall(r"^fix pts_(\w+) .*? nspheres (\d+) .*? mass (\S+) inertia_tensor "
                       r"(\S+) 0.0 0.0 (\S+) 0.0 (\S+) use_density", lig, re.M)
    assert [f[0] for f in fixes] == ["small", "medium", "large", "semi"]
    for name, ns, mass, Ixx, Iyy, Izz in fixes:
        t = kg[name]
        assert int(ns) == len(t.radii)
        assert float(mass) == t.mass(STALK.density)
        np.testing.assert_array_equal([float(Ixx), float(Iyy), float(Izz)],
                                      t.inertia(STALK.density))
        ms = np.loadtxt(out / "liggghts" / "templates" / f"{name}.ms")
        np.testing.assert_array_equal(ms[:, :3], t.centers)
        np.testing.assert_array_equal(ms[:, 3], t.radii)
        # EDEM: the same spheres and mass properties
        rows = list(csv.reader(ln for ln in (out / "edem" / "shapes" / f"{name}.csv")
                               .read_text().splitlines() if not ln.startswith("#")))
        assert rows[0] == ["X [m]", "Y [m]", "Z [m]", "Radius [m]"]
        np.testing.assert_array_equal(np.array(rows[1:], float),
                                      np.column_stack([t.centers, t.radii]))
        head = (out / "edem" / "shapes" / f"{name}.csv").read_text()
        assert f"Mass {float(mass)!r} kg" in head
    # the medium stalk: a cylinder of 18.3 mm x 24 mm (V = pi R^2 L), mass rho V
    V = math.pi * 0.00915 ** 2 * 0.024
    assert float(fixes[1][2]) == pytest.approx(1090 * V, rel=1e-12)
    # the pinned pair of the slope test: twice the medium mass (kgsim.experiments.slope)
    slope = (out / "liggghts" / "slope.in").read_text()
    m = re.search(r"pts_pair .*? mass (\S+) ", slope)
    assert float(m.group(1)) == pytest.approx(2 * 1090 * V, rel=1e-12)


def test_bounce_release_puts_lowest_point_at_350_mm(out):
    from kgsim.experiments._rot import quat_rotate
    from kgsim.experiments.bounce import orientation_quat
    from kgsim.shapes import paper_templates
    t = paper_templates()["medium"]
    for tilt in (0, 15, 30):
        d = {}
        for ln in (out / "liggghts" / "bounce_release" / f"medium_tilt{tilt}.in").read_text() \
                .splitlines():
            if ln.startswith("variable"):
                d[ln.split()[1]] = float(ln.split()[3])
        q = np.array([d["QW"], d["QX"], d["QY"], d["QZ"]])
        np.testing.assert_allclose(q, orientation_quat((tilt, 0.0), None), atol=1e-15)
        low = np.min(quat_rotate(q, t.centers)[:, 2] - t.radii) + d["Z0"]
        assert low == pytest.approx(0.35, abs=1e-12)


def test_edem_table_words_and_values(out):
    text = (out / "edem" / "interactions.csv").read_text()
    assert "Hertz-Mindlin (no slip)" in text and "Type A" in text
    rows = list(csv.DictReader(ln for ln in text.splitlines() if not ln.startswith("#")))
    assert [(r["Material 1"], r["Material 2"]) for r in rows] == [("stalk", "stalk"),
                                                                  ("stalk", "steel")]
    for r in rows:
        pre = f"{r['Material 1']}_{r['Material 2']}_"
        assert float(r["Coefficient of Restitution (CR) [-]"]) == CAL[pre + "cr"]["value"]
        assert float(r["Coefficient of Static Friction (CSF) [-]"]) == CAL[pre + "csf"]["value"]
        assert float(r["Coefficient of Rolling Friction (CRF) [-]"]) == CAL[pre + "crf"]["value"]
    assert rows[1]["CR pinned by data"] == "yes" and rows[0]["CR pinned by data"] == "no"
    assert float(rows[1]["u(CSF)"]) == CAL["stalk_steel_csf"]["uncertainty"]
    assert "Hertz-Mindlin (no slip)" in (out / "edem" / "README.md").read_text()


def test_yade_script_parses_and_holds_the_values(out):
    src = (out / "yade" / "kgcal_yade.py").read_text()
    tree = ast.parse(src)
    cal = next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
               and getattr(n.targets[0], "id", "") == "CAL")
    vals = {k.arg: ast.literal_eval(k.value) for k in cal.value.keywords}
    assert vals == {n: CAL[n]["value"] for n in PARAMETER_NAMES}
    assert "Law2_ScGeom_MindlinPhys_Mindlin" in src and "appendClumped" in src


def _yade_assign(tree, name):
    return next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                and getattr(n.targets[0], "id", "") == name)


def test_yade_templates_match_kgsim_and_damp_with_the_body_mass(out):
    from kgsim.experiments.bounce import BounceConfig
    from kgsim.materials import STALK
    from kgsim.scene import rayleigh_time
    from kgsim.shapes import paper_templates
    src = (out / "yade" / "kgcal_yade.py").read_text()
    tree = ast.parse(src)
    tpl = {}
    for n in ast.walk(tree):        # TEMPLATES['name'] = dict(mass=..., inertia=..., spheres=...)
        if (isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Subscript)
                and getattr(n.targets[0].value, "id", "") == "TEMPLATES"):
            tpl[ast.literal_eval(n.targets[0].slice)] = {
                k.arg: ast.literal_eval(k.value) for k in n.value.keywords}
    kg = paper_templates()
    assert sorted(tpl) == sorted(["small", "medium", "large", "semi"])
    for name, t in tpl.items():
        ref = kg[name]
        assert t["mass"] == pytest.approx(ref.mass(STALK.density), rel=1e-12)
        assert t["inertia"] == pytest.approx(tuple(ref.inertia(STALK.density)), rel=1e-12)
        sph = np.array(t["spheres"])
        assert np.allclose(sph[:, :3], ref.centers) and np.allclose(sph[:, 3], ref.radii)
    # the bounce's stalk: its spheres' own inertia has the solid's principal axes, so Yade's
    # clump frame (the spheres' principal axes) differs from the template's only by a turn
    # that keeps the diagonal (add_stalk rotates the solid's tensor into it)
    sph = np.array(tpl["medium"]["spheres"])
    c, r = sph[:, :3], sph[:, 3]
    m = r ** 3
    c0 = c - (m[:, None] * c).sum(0) / m.sum()
    I = sum(mi * ((0.4 * ri * ri + ci @ ci) * np.eye(3) - np.outer(ci, ci))
            for mi, ci, ri in zip(m, c0, r))
    assert np.abs(I - np.diag(np.diag(I))).max() < 1e-12 * np.trace(I)
    assert np.linalg.norm((m[:, None] * c).sum(0) / m.sum()) < 1e-12
    # contacts of a clump's spheres are damped with the body's mass, as kgsim and LIGGGHTS do
    assert ast.literal_eval(_yade_assign(tree, "DAMPING_MASS").value) == "body"
    assert "O.bodies[i].state.mass = t[\"mass\"]" in src
    assert "Ig2_Wall_Sphere_ScGeom(hertzian=True)" in src
    # the bounce runs at kgsim's step: 0.02 of the Rayleigh time of the 4.5 mm sphere
    bounce = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)
                  and n.name == "bounce")
    dt = ast.literal_eval(bounce.args.defaults[-1])
    tr = rayleigh_time(float(kg["medium"].radii.min()), STALK.density, STALK.shear_modulus,
                       STALK.poisson)
    assert dt == pytest.approx(BounceConfig().dt_fraction * tr, rel=1e-12)
    assert [a.arg for a in bounce.args.args] == ["tilt_deg", "out", "H0", "dt"]


@pytest.mark.parametrize("target,src", [("liggghts", "materials.in"),
                                        ("edem", "interactions.csv")])
def test_import_then_export_round_trips(out, tmp_path, target, src):
    assert main(["import", str(out / target / src), "-o", str(tmp_path / "imp")]) == 0
    cj = tmp_path / "imp" / "calibration.json"
    back = json.loads(cj.read_text())["parameters"]
    for n in PARAMETER_NAMES:       # value, uncertainty, pinned flag, interval, source
        assert back[n] == CAL[n], n
    orig, new = read_calibration(FIXTURE), read_calibration(cj)
    assert new.digest() == orig.digest() and new.rolling_model == "cdt"
    assert main(["export", str(cj), "--to", target, "-o", str(tmp_path / "again")]) == 0
    a = sorted(p.relative_to(out / target) for p in (out / target).rglob("*") if p.is_file())
    b = sorted(p.relative_to(tmp_path / "again") for p in (tmp_path / "again").rglob("*")
               if p.is_file())
    assert a == b
    for rel in a:
        x = (out / target / rel).read_text().splitlines()
        y = (tmp_path / "again" / rel).read_text().splitlines()
        diff = [(i, p, q) for i, (p, q) in enumerate(zip(x, y)) if p != q]
        assert len(x) == len(y)
        # only the line naming the calibration.json file (its own hash) may differ
        assert all("calibration: calibration.json sha256" in p for _, p, _ in diff), diff
        assert len(diff) <= 1
    # and the imported set is a fixed point: import(export(imported)) == imported
    assert main(["import", str(tmp_path / "again" / src), "-o", str(tmp_path / "imp2")]) == 0
    j1, j2 = (json.loads((tmp_path / d / "calibration.json").read_text())
              for d in ("imp", "imp2"))
    assert j1["parameters"] == j2["parameters"]


def test_imported_set_feeds_kg_compare(out, tmp_path):
    from pipelines.models import load_calibration
    import_set(out / "liggghts" / "materials.in", tmp_path)
    params, effects, values = load_calibration(tmp_path / "calibration.json")
    assert values == {n: CAL[n]["value"] for n in PARAMETER_NAMES}
    assert params.stalk_steel_cr == CAL["stalk_steel_cr"]["value"] and effects == {}


def test_foreign_liggghts_block_with_other_types_and_model(tmp_path):
    p = tmp_path / "lab.in"
    p.write_text("fix a all property/global youngsModulus peratomtype 2e11 5e6 3e7\n"
                 "fix b all property/global coefficientRestitution peratomtypepair 3 "
                 "0.9 0.6 0.6  0.6 0.3 0.5  0.6 0.5 0.4\n"
                 "fix c all property/global coefficientFriction peratomtypepair 3 "
                 "0.1 0.2 0.2  0.2 0.3 0.35  0.2 0.35 0.5\n"
                 "fix d all property/global coefficientRollingFriction peratomtypepair 3 "
                 "0 0 0  0 0.01 0.02  0 0.02 0.05\n"
                 "pair_style gran model hertz tangential history rolling_friction epsd\n")
    path, cs, warns = import_set(p, tmp_path / "o", stalk_type=3, steel_type=2)
    assert cs.values() == {"stalk_steel_csf": 0.35, "stalk_steel_cr": 0.5,
                           "stalk_stalk_cr": 0.4, "stalk_stalk_csf": 0.5,
                           "stalk_stalk_crf": 0.05, "stalk_steel_crf": 0.02}
    assert cs.rolling_model == "epsd"
    assert all(e.uncertainty is None and e.pinned_by_data is None
               for e in cs.parameters.values())
    assert any("youngsModulus of stalk (type 3) is 3e+07" in w for w in warns)


# ----------------------------------------------------------------------------- bad input
def _err(argv, capsys) -> str:
    assert main(argv) == 2
    return capsys.readouterr().err


def test_missing_file_is_a_clear_error(tmp_path, capsys):
    e = _err(["export", str(tmp_path / "nope.json"), "--to", "edem", "-o", str(tmp_path)], capsys)
    assert "nope.json: calibration file not found" in e and "Traceback" not in e
    e = _err(["import", str(tmp_path / "x.in"), "-o", str(tmp_path)], capsys)
    assert "x.in: LIGGGHTS material block not found" in e


def test_impossible_restitution_is_refused(tmp_path, capsys):
    d = json.loads(FIXTURE.read_text())
    d["parameters"]["stalk_steel_cr"]["value"] = 1.2
    (tmp_path / "c.json").write_text(json.dumps(d))
    e = _err(["export", str(tmp_path / "c.json"), "--to", "liggghts", "-o", str(tmp_path / "o")],
             capsys)
    assert "'stalk_steel_cr'" in e and "(0, 1]" in e and "1.2" in e
    assert not (tmp_path / "o").exists()
    d["parameters"]["stalk_steel_cr"]["value"] = 0.6
    del d["parameters"]["stalk_stalk_crf"]
    (tmp_path / "c.json").write_text(json.dumps(d))
    e = _err(["export", str(tmp_path / "c.json"), "--to", "edem", "-o", str(tmp_path / "o")],
             capsys)
    assert "parameters missing: stalk_stalk_crf" in e


def test_bad_edem_tables_name_row_and_column(out, tmp_path, capsys):
    good = (out / "edem" / "interactions.csv").read_text()
    bad = tmp_path / "t.csv"
    bad.write_text(good.replace("Coefficient of Static Friction (CSF) [-]", "Friction"))
    e = _err(["import", str(bad), "-o", str(tmp_path / "o")], capsys)
    assert "t.csv" in e and "no column for CSF" in e
    lines = good.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("stalk,steel"))
    row = lines[k].split(",")
    row[2] = "1.3"
    lines[k] = ",".join(row)
    bad.write_text("\n".join(lines) + "\n")
    e = _err(["import", str(bad), "-o", str(tmp_path / "o")], capsys)
    assert f"line {k + 1}, column 'Coefficient of Restitution (CR) [-]'" in e
    assert "stalk_steel_cr" in e and "(0, 1]" in e
    row[2] = "abc"
    lines[k] = ",".join(row)
    bad.write_text("\n".join(lines) + "\n")
    e = _err(["import", str(bad), "-o", str(tmp_path / "o")], capsys)
    assert "expected a number, got 'abc'" in e
    assert not (tmp_path / "o" / "calibration.json").exists()


def test_bad_liggghts_blocks(out, tmp_path, capsys):
    good = (out / "liggghts" / "materials.in").read_text()
    bad = tmp_path / "m.in"
    bad.write_text(good.replace("coefficientFriction peratomtypepair 2 0.4 ",
                                "coefficientFriction peratomtypepair 2 -0.4 "))
    e = _err(["import", str(bad), "-o", str(tmp_path / "o")], capsys)
    assert "m.in, line" in e and "stalk_stalk_csf" in e and ">= 0" in e
    bad.write_text("\n".join(ln for ln in good.splitlines() if "RollingFriction" not in ln))
    e = _err(["import", str(bad), "-o", str(tmp_path / "o")], capsys)
    assert "no 'fix ... property/global' for coefficientRollingFriction" in e
    bad.write_text(good.replace("peratomtypepair 2 0.45 ", "peratomtypepair 2 0.45 0.1 "))
    e = _err(["import", str(bad), "-o", str(tmp_path / "o")], capsys)
    assert "needs 4 values, got 5" in e
    bad.write_text(good.replace("rolling_friction cdt", "rolling_friction luding"))
    e = _err(["import", str(bad), "-o", str(tmp_path / "o")], capsys)
    assert "rolling_friction luding" in e


def test_an_edited_value_drops_its_exported_uncertainty(out, tmp_path):
    text = (out / "liggghts" / "materials.in").read_text()
    v = repr(CAL["stalk_steel_csf"]["value"])
    p = tmp_path / "m.in"
    p.write_text(text.replace(f"0.4 {v} {v} {v}", "0.4 0.5 0.5 0.5"))
    _, cs, warns = import_set(p, tmp_path / "o")
    e = cs.parameters["stalk_steel_csf"]
    assert e.value == 0.5 and e.uncertainty is None and e.pinned_by_data is None
    assert any("stalk_steel_csf: the value 0.5 differs" in w for w in warns)
    assert cs.parameters["stalk_steel_cr"].uncertainty == CAL["stalk_steel_cr"]["uncertainty"]


def test_decks_use_kgsims_time_steps(out):
    # kgsim's bounce ran at dt = 3.0981783249893734e-06 s (engine_info of run_bounce: 0.02 of
    # the Rayleigh time pi R sqrt(rho/G) / (0.1631 nu + 0.8766) of the 4.5 mm stalk sphere)
    TR = math.pi * 0.0045 * math.sqrt(1090 / 10.45e6) / (0.1631 * 0.34 + 0.8766)
    steps = {"bounce.in": 0.02 * TR, "slope.in": 0.15 * TR, "pile.in": 0.15 * TR / 2,
             "throw.in": 0.15 * TR / 2}
    assert steps["bounce.in"] == pytest.approx(3.0981783249893734e-06, rel=1e-12)
    for deck, dt in steps.items():
        m = re.search(r"^variable DT\s+index (\S+)", (out / "liggghts" / deck).read_text(), re.M)
        assert float(m.group(1)) == pytest.approx(dt, rel=1e-12), deck


def test_output_folder_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("x")
    e = _err(["export", str(FIXTURE), "--to", "yade", "-o", str(f)], capsys)
    assert "exists and is not a folder" in e
