"""Campaigns: run specs and their hash keys, the SQLite results store, the process/Dask
runner, the declarative campaign file, and ``run_campaign`` (what ``kg calibrate`` calls).

Public API
----------
RunSpec, Simulator, run_key, ResultStore, Runner, Campaign, load_campaign, LabSummary,
run_campaign
"""
from .config import Campaign, load_campaign
from .lab import LabSummary
from .runner import Runner
from .spec import RunSpec, Simulator, run_key
from .store import ResultStore

__all__ = ["RunSpec", "Simulator", "run_key", "ResultStore", "Runner", "Campaign",
           "load_campaign", "LabSummary", "run_campaign"]


def __getattr__(name):
    # lazy: run_campaign pulls in the calibrators, which import this package's modules
    if name == "run_campaign":
        from .api import run_campaign
        return run_campaign
    raise AttributeError(name)
