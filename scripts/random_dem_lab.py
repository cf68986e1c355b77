"""Draw a DEM-made lab's truth at random, so that no one chooses it: a parameter set inside
the middle 80 % of each box of the joint campaign (``pipelines/data/campaign_joint.toml``) and
a lab seed, both from ``os.urandom``; writes the set to ``OUT/params.json`` and the seed to
``OUT/seed`` and prints the commands that make and calibrate the lab (docs/campaign.md, "On a
quick DEM-made lab").

    python3 scripts/random_dem_lab.py /tmp/rl1
    # kg synth /tmp/rl1/lab --from-dem --quick --params /tmp/rl1/params.json --seed N
    # kg calibrate /tmp/rl1/lab -o /tmp/rl1/cal --quick --campaign joint
    python3 scripts/random_dem_lab.py /tmp/rl1 --score /tmp/rl1/cal

``--score CAL`` scores a calibration of the lab against its truth (OUT/params.json) by the
issue's measure: per parameter the error, the 95 % interval's width, whether it covers the
truth, whether the estimate is within 0.03 with an interval at most 0.15 wide, and what
pinned it; then calibration.json's ``simulations`` (at most 100).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    import numpy as np

    from pipelines.campaign.config import load_campaign

    argv = sys.argv[1:] if argv is None else argv
    if len(argv) == 3 and argv[1] == "--score":
        return score(Path(argv[0]), Path(argv[2]))
    if len(argv) != 1:
        print(__doc__)
        return 2
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    bounds = load_campaign("joint", quick=True).bounds()
    rng = np.random.default_rng(int.from_bytes(os.urandom(8), "little"))
    params = {k: round(float(lo + (hi - lo) * rng.uniform(0.1, 0.9)), 3)
              for k, (lo, hi) in bounds.items()}
    seed = int.from_bytes(os.urandom(3), "little")
    (out / "params.json").write_text(json.dumps(params, indent=1) + "\n")
    (out / "seed").write_text(f"{seed}\n")
    print(json.dumps(params))
    print(f"kg synth {out / 'lab'} --from-dem --quick --params {out / 'params.json'} "
          f"--seed {seed}")
    print(f"kg calibrate {out / 'lab'} -o {out / 'cal'} --quick --campaign joint")
    return 0


def score(out: Path, cal: Path) -> int:
    truth = json.loads((out / "params.json").read_text())
    res = json.loads((cal / "calibration.json").read_text())
    print("| parameter | truth | estimate | error | 95 % interval | width | covers | "
          "within 0.03, width <= 0.15 | pinned by |")
    print("|---|---|---|---|---|---|---|---|---|")
    ok_all = True
    for name, t in truth.items():
        p = res["parameters"][name]
        lo, hi = p["interval"]
        err, width = p["value"] - t, hi - lo
        covers = lo <= t <= hi
        ok = covers and abs(err) <= 0.03 and width <= 0.15
        ok_all &= ok
        by = p.get("pinned_by") or ("pinned" if p["pinned_by_data"] else "not pinned")
        print(f"| {name} | {t:.3f} | {p['value']:.3f} | {err:+.3f} | {lo:.3f}-{hi:.3f} | "
              f"{width:.3f} | {'yes' if covers else 'no'} | {'yes' if ok else 'no'} | "
              f"{by} (sd {p['uncertainty']:.3f}) |")
    sims = int(res["simulations"])
    print(f"simulations {sims} (at most 100: {'yes' if sims <= 100 else 'no'}); all six within "
          f"0.03 with a covering interval <= 0.15: {'yes' if ok_all and sims <= 100 else 'no'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
