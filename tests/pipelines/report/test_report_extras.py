"""The report's table of the observables beyond the paper's: counts, means and the reason a
trial has no value, from measurements.csv."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipelines.report import build_report, save_report
from pipelines.report.example import write_example_out


def test_extra_observables_table(tmp_path, no_figures):
    out = write_example_out(tmp_path / "out", seed=3)
    m = pd.read_csv(out / "measurements.csv")
    b = m.index[(m["test"] == "bounce") & (m["surface"] == "steel")
                & (m["release_height_mm"] == 350)]
    m["e2"] = np.nan
    m["e2_u"] = np.nan
    m.loc[b[:2], "e2"] = [0.40, 0.44]
    m.loc[b[:2], "e2_u"] = [0.01, 0.03]
    m["extras_reasons"] = ""
    m.loc[b[2:], "extras_reasons"] = "H2_mm: second bounce not in the recording | e2: second bounce not in the recording"
    m.to_csv(out / "measurements.csv", index=False)
    rep = build_report(out)
    assert "Observables beyond the paper" in "".join(s.html for s in rep.sections)
    save_report(rep)
    t = pd.read_csv(out / "report_tables" / "lab-extra-observables.csv")
    row = t[(t["observable"] == "e2") & (t["condition"] == "surface=steel;release_height_mm=350")]
    assert len(row) == 1
    r = row.iloc[0]
    assert r["measured"] == 2 and r["trials"] == len(b)
    assert r["mean"] == pytest.approx(0.42) and r["mean_u"] == pytest.approx(0.02)
    assert r["commonest_reason_missing"] == "second bounce not in the recording"
