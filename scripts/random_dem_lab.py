"""Draw a DEM-made lab's truth at random, so that no one chooses it: a parameter set inside
the middle 80 % of each box of the joint campaign (``pipelines/data/campaign_joint.toml``) and
a lab seed, both from ``os.urandom``; writes the set to ``OUT/params.json`` and the seed to
``OUT/seed`` and prints the commands that make and calibrate the lab (docs/campaign.md, "On a
quick DEM-made lab").

    python3 scripts/random_dem_lab.py /tmp/rl1
    # kg synth /tmp/rl1/lab --from-dem --quick --params /tmp/rl1/params.json --seed N
    # kg calibrate /tmp/rl1/lab -o /tmp/rl1/cal --quick --campaign joint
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


if __name__ == "__main__":
    raise SystemExit(main())
