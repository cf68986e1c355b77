"""Re-make the pile part of the DEM sample lab (sample_media/dem) with the current pile code.

The DEM lab's pile truth (truth.csv, pile rows) is what ``kgvision.measure.pile`` measures on
the exact silhouette of each view (``pipelines.render_lab.from_dem.DemPileProfile``), so a change of
the pile definition changes the truth. The silhouettes are not stored in the sample, and the
engine has changed since the sample was made (the same seed no longer gives the same pile), so
this re-simulates the pile exactly as ``regenerate.sh`` does (``kg synth --from-dem --quick
--params params.json --seed 1``, pile only: seed 1000), renders its photos and replaces only
the pile's photos and its rows of runs.csv and truth.csv; the bounce, slope and throw runs are
left as they are.

    taskset -c 1 env NUMBA_NUM_THREADS=1 python3 scripts/pile_sample_refresh.py [--lab sample_media/dem]

Last line: the number of pile photos and the mean of their true angles.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _merge(old: Path, new: Path, is_pile) -> pd.DataFrame:
    a = pd.read_csv(old, dtype=str, keep_default_na=False)
    b = pd.read_csv(new, dtype=str, keep_default_na=False)
    pile = a.apply(is_pile, axis=1).to_numpy()
    at = int(pile.argmax()) if pile.any() else len(a)      # the pile rows stay where they were
    before, after = a.iloc[:at], a.iloc[at:]
    after = after[~pile[at:]]
    cols = list(a.columns) + [c for c in b.columns if c not in a.columns]
    out = pd.concat([before, b, after], ignore_index=True).reindex(columns=cols).fillna("")
    out.to_csv(old, index=False)
    return out


def main(argv=None):
    from pipelines.render_lab.from_dem import write_dem_lab
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lab", default=str(ROOT / "sample_media" / "dem"))
    ap.add_argument("--seed", type=int, default=1, help="the lab's seed (regenerate.sh: 1)")
    a = ap.parse_args(argv)
    lab = Path(a.lab)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp) / "lab"
        truth = write_dem_lab(t, ("pile",), quick=True, params=lab / "params.json",
                              seed=a.seed)
        if truth.empty:
            raise SystemExit("the pile simulation failed; the sample is left as it was")
        shutil.rmtree(lab / "pile", ignore_errors=True)
        shutil.copytree(t / "pile", lab / "pile")
        _merge(lab / "runs.csv", t / "runs.csv", lambda r: r["test"] == "pile")
        _merge(lab / "truth.csv", t / "truth.csv",
               lambda r: str(r["run_id"]).startswith("dem_pile_"))
    ang = truth["angle_deg"].astype(float)
    print(truth.to_string(index=False))
    print(f"pile_sample_refresh: {len(truth)} pile photos, true angles {ang.min():.2f}-"
          f"{ang.max():.2f} deg, mean {ang.mean():.2f} deg")


if __name__ == "__main__":
    main()
