"""Fixtures shared by the report tests."""
from __future__ import annotations

import cv2
import numpy as np
import pytest


@pytest.fixture
def no_figures(monkeypatch):
    """Tests of messages and tables need not render figures: a 1x1 PNG stands in."""
    import matplotlib.pyplot as plt
    from pipelines.report.sections import _common as _sections

    ok, png = cv2.imencode(".png", np.zeros((1, 1, 3), np.uint8))

    def fake(fig, dpi=100):
        plt.close(fig)
        return png.tobytes()
    monkeypatch.setattr(_sections, "fig_to_png", fake)
