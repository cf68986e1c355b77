"""``kg rsm`` on the shipped Table 7 CSV, and on bad tables."""
import json
from importlib import resources

import numpy as np
import pandas as pd
import pytest

from pipelines import cli
from pipelines.paper import tables
from pipelines.rsm import paper_table7

T8 = tables()["stacking_test"]["anova_table8"]
CSV = str(resources.files("pipelines").joinpath("data/table7_ccd.csv"))
LEVELS = "X1=0.35:0.45@1.682,X2=0.04:0.10@1.682,X3=0.10:0.20@1.682"
ROWS = ["Model", "X1", "X2", "X3", "X1:X2", "X1:X3", "X2:X3", "X1^2", "X2^2", "X3^2",
        "Residual", "Lack of fit", "Pure error", "Total"]
PAPER = ["model", "X1", "X2", "X3", "X1X2", "X1X3", "X2X3", "X1^2", "X2^2", "X3^2",
         "residual", "lack_of_fit", "pure_error", "total"]


def test_shipped_csv_is_table7_from_paper_tables():
    shipped = pd.read_csv(CSV)
    built, _ = paper_table7()
    pd.testing.assert_frame_equal(shipped, built, check_dtype=False)


def test_kg_rsm_writes_table8(tmp_path, capsys):
    out = tmp_path / "rsm"
    rc = cli.main(["rsm", CSV, "--factors", "X1,X2,X3", "--response", "d", "--levels", LEVELS,
                   "-o", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "Lack of fit" in printed and "R^2 = 0.9518" in printed
    a = pd.read_csv(out / "anova.csv")
    assert list(a.columns) == ["source", "sum_sq", "df", "mean_sq", "F", "p"]
    assert list(a["source"]) == ROWS
    for ours, paper in zip(ROWS, PAPER):
        row = a.set_index("source").loc[ours]
        assert abs(row["sum_sq"] - T8[paper]["ss"]) < 0.05, ours
        assert row["df"] == T8[paper]["df"], ours
        if "F" in T8[paper]:
            assert row["F"] == pytest.approx(T8[paper]["F"], rel=0.02), ours
    c = pd.read_csv(out / "coefficients.csv").set_index("term")
    assert c.loc["X2^2", "actual"] == pytest.approx(7093.08, rel=1e-3)     # Eq. 7
    assert c.loc["X1", "coded"] == pytest.approx(1.0237, abs=1e-4)
    opt = json.loads((out / "optimum.json").read_text())
    x = np.array([opt["optimum"]["actual"][k] for k in ("X1", "X2", "X3")])
    assert np.linalg.norm(x - [0.393, 0.072, 0.144]) < 0.003
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 6 and all((out / p).stat().st_size > 5000 for p in pngs)


def test_actual_units_give_the_same_anova(tmp_path):
    out = tmp_path / "act"
    rc = cli.main(["rsm", CSV, "--actual", "--factors",
                   "stalk_stalk_csf,stalk_stalk_crf,stalk_steel_crf", "--response", "d",
                   "--eliminate", "0.05", "--no-plots", "-o", str(out)])
    assert rc == 0
    a = pd.read_csv(out / "anova.csv")
    np.testing.assert_allclose(a["sum_sq"], [T8[p]["ss"] for p in PAPER], atol=0.05)
    red = pd.read_csv(out / "anova_reduced.csv")
    assert "X1:X3" not in set(red["source"]) and len(red) == 12
    opt = json.loads((out / "optimum.json").read_text())
    assert opt["eliminated"] == ["stalk_stalk_crf:stalk_steel_crf",
                                 "stalk_stalk_csf:stalk_steel_crf"]
    assert opt["optimum"]["actual"]["stalk_steel_crf"] == pytest.approx(0.144, abs=1e-3)


def _bad(tmp_path, capsys, text, *extra):
    p = tmp_path / "design.csv"
    p.write_text(text)
    rc = cli.main(["rsm", str(p), "--factors", "X1,X2", "--response", "d", *extra])
    return rc, capsys.readouterr().err


GOOD = "X1,X2,d\n" + "".join(f"{a},{b},{a * a + b}\n" for a, b in
                             [(-1, -1), (1, -1), (-1, 1), (1, 1), (-1.414, 0), (1.414, 0),
                              (0, -1.414), (0, 1.414), (0, 0), (0, 0), (0, 0)])


def test_bad_tables_give_clear_messages(tmp_path, capsys):
    rc, err = _bad(tmp_path, capsys, GOOD.replace("-1.414,0,", "-1.414,zero,", 1))  # row 5
    assert rc == 2 and "design.csv, row 5, column 'X2': expected a number, got 'zero'" in err
    rc, err = _bad(tmp_path, capsys, GOOD.replace("X2,d", "X3,d"))
    assert rc == 2 and "no column(s) 'X2'" in err and "['X1', 'X3', 'd']" in err
    rc, err = _bad(tmp_path, capsys, "\n".join(GOOD.splitlines()[:5]) + "\n")
    assert rc == 2 and "4 runs cannot fit the full quadratic" in err
    rc, err = _bad(tmp_path, capsys, GOOD, "--levels", "X1=0.5")
    assert rc == 2 and "--levels: cannot read 'X1=0.5'" in err
    rc, err = _bad(tmp_path, capsys, GOOD, "--levels", "Q=0:1")
    assert rc == 2 and "'Q' is not one of the factors" in err
    rc = cli.main(["rsm", str(tmp_path / "missing.csv"), "--factors", "X1", "--response", "d"])
    assert rc == 2 and "no such file" in capsys.readouterr().err
    assert "Traceback" not in err
    # the good table works and finds y = a^2 + b's minimum at the lower b bound
    rc, _ = _bad(tmp_path, capsys, GOOD)
    assert rc == 0
