"""The statistics the calibrators use, from ``pipelines.doe``, ``pipelines.rsm``,
``pipelines.sweep`` and ``pipelines.identifiability`` (owned by their own modules; this file
only adapts their results to the campaign's tables)."""
from __future__ import annotations

import importlib

import numpy as np


def _opt(name):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            return None
        raise


def sweep_module():
    return _opt("pipelines.sweep")


def identifiability_module():
    return _opt("pipelines.identifiability")
