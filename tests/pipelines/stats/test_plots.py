"""pipelines.plots: the figures show the fitted surface and mark the optimum where it is."""
import numpy as np
import pytest

from pipelines.paper import tables
from pipelines.plots import contour_figure, sweep_figure
from pipelines.rsm import fit_quadratic, optimize_response, paper_table7
from pipelines.sweep import fit_sweep, invert_sweep


def test_contour_marks_the_optimum_in_actual_units(tmp_path):
    df, cod = paper_table7()
    fit = fit_quadratic(df, ["X1", "X2", "X3"], "d", codings=cod)
    opt = optimize_response(fit)
    fig = contour_figure(fit, "X1", "X2", optimum=opt)
    ax = fig.axes[0]
    (marker,) = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    assert marker.get_xdata()[0] == pytest.approx(opt.actual["X1"])
    assert marker.get_ydata()[0] == pytest.approx(opt.actual["X2"])
    assert ax.get_xlim()[0] == pytest.approx(0.35, abs=1e-3)     # axes in actual units
    fig.savefig(tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 5000


def test_sweep_figure_shows_the_inversion():
    s = tables()["bounce_stalk_steel"]
    fit = fit_sweep(s["sim_cr_levels"], s["sim_bounce_mm"], x_name="cr", y_name="h_mm")
    inv = invert_sweep(fit, 99.8, 1.0)
    fig = sweep_figure(fit, s["sim_cr_levels"], s["sim_bounce_mm"], inversion=inv)
    ax = fig.axes[0]
    curve = ax.get_lines()[0]
    np.testing.assert_allclose(curve.get_ydata(), fit(curve.get_xdata()))
    assert any("cr = 0.6569" in t.get_text() for t in ax.get_legend().get_texts())
