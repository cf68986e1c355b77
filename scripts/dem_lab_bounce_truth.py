"""Recompute the bounce rows of a DEM lab's truth.csv with the current definition.

A DEM lab (``kg synth --from-dem``) records each bounce drop's release tilt and stalk-row miss
in ``dem_params.json``; replaying them (``kgsim.experiments.bounce.run_bounce`` with the
lab's parameters) gives the same motion, and ``lab_analysis`` of it the DEM's H0, H1 and e by
the definition now in force (docs/lab_format.md, bounce conventions). Prints old against new
per run; ``--write`` replaces the bounce rows of truth.csv (the other tests' rows are kept as
they are). Last line: how many rows changed and by how much at most.

    python3 scripts/dem_lab_bounce_truth.py sample_media/dem            # report only
    python3 scripts/dem_lab_bounce_truth.py sample_media/dem --write
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("lab")
    ap.add_argument("--write", action="store_true")
    a = ap.parse_args(argv)

    import pandas as pd

    from kgsim.experiments import Params
    from kgsim.experiments.bounce import BounceConfig, run_bounce

    lab = Path(a.lab)
    meta = json.loads((lab / "dem_params.json").read_text())
    params = Params.from_dict(meta["params"])
    runs = pd.read_csv(lab / "runs.csv", dtype=str, keep_default_na=False).set_index("run_id")
    truth = pd.read_csv(lab / "truth.csv", dtype=str, keep_default_na=False)
    new = {}
    for tr in meta["bounce_protocol"]["trials"]:
        rid = tr["run_id"]
        if rid not in runs.index:
            continue
        r = runs.loc[rid]
        cfg = BounceConfig(H0_mm=float(r["release_height_mm"]), surface=r["surface"],
                           orientation=(float(tr["tilt_deg"]), 0.0),
                           drop_offset=tr["drop_offset"])
        # the lab's seed (write_dem_lab: seed * 1000 + repeat); with the tilt and the miss
        # given, no draw depends on it
        rec = run_bounce(cfg, params, seed=int(meta["seed"]) * 1000, run_id=rid)
        if not rec:
            print(f"{rid}: {rec.message}")
            continue
        new[rid] = {"H0_mm": rec.H0_mm, "H1_mm": rec.H1_mm, "e": rec.e, "flags": rec.flags}
    worst, changed = 0.0, 0
    for i, row in truth.iterrows():
        rid = row["run_id"]
        if rid not in new:
            continue
        old = float(row["H1_mm"])
        d = new[rid]["H1_mm"] - old
        worst = max(worst, abs(d))
        changed += abs(d) > 5e-6
        print(f"{rid:<28} H1 {old:9.4f} -> {new[rid]['H1_mm']:9.4f} ({d:+.4f})  "
              f"{';'.join(new[rid]['flags'])}")
        if a.write:
            for k in ("H0_mm", "H1_mm", "e"):
                truth.at[i, k] = f"{new[rid][k]:.6f}"
    if a.write:
        truth.to_csv(lab / "truth.csv", index=False)
    print(f"{len(new)} bounce rows replayed, {changed} changed, largest H1 change "
          f"{worst:.4f} mm{' (written)' if a.write else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
