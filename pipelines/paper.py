"""The study's numbers (``data/paper_tables.json``), the test oracles of the suite.

Transcribed from "Establishment and calibration of discrete element model of King
Grass stalk based on throwing test"; the ``notes`` list where the paper contradicts
itself.
"""
from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources


@lru_cache(maxsize=1)
def tables() -> dict:
    return json.loads(resources.files("pipelines").joinpath("data/paper_tables.json").read_text())


CALIBRATED = {
    "stalk_steel_csf": 0.372, "stalk_steel_cr": 0.656, "stalk_stalk_cr": 0.523,
    "stalk_stalk_csf": 0.393, "stalk_stalk_crf": 0.072, "stalk_steel_crf": 0.144,
}
PARAMETER_NAMES = tuple(CALIBRATED)
