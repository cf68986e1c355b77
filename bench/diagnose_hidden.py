"""kg diagnose on the fixed hidden-effect folders (sample_media/hidden_1..6): the table of
docs/diagnosis.md.

Each folder is measured by kgvision into a temporary folder and diagnosed against the paper's
calibrated parameters (``pipelines.diagnosis.run_diagnosis``, as
``tests/pipelines/diagnose/test_hidden_labs.py`` does); prints per folder the verdict's best
candidate, the error before and after it and its delta BIC, and on the last line how many of
the folders with a candidate effect ranked it first, with the CPU other processes used.

    python3 bench/diagnose_hidden.py [--folders hidden_1,hidden_3]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the effect each folder was made with (sample_media/hidden_*/README or the test's docstring);
# None: no effect, or one that is not a candidate (Magnus lift)
TRUTH = {"hidden_1": "quadratic_drag", "hidden_2": "viscoelastic_restitution",
         "hidden_3": "air_jet", "hidden_4": None, "hidden_5": None, "hidden_6": "cohesion"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--folders", default=",".join(TRUTH))
    a = ap.parse_args()
    from kgsim.experiments import Params
    from kgsim.sysload import busy_cpu_s
    from pipelines.diagnosis import run_diagnosis
    from pipelines.models import measure_or_reuse

    b0, c0, t0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    first = tried = 0
    with tempfile.TemporaryDirectory() as tmp:
        for name in [f.strip() for f in a.folders.split(",") if f.strip()]:
            lab = ROOT / "sample_media" / name
            if not (lab / "runs.csv").is_file():
                print(f"{name}: no such sample folder, skipped")
                continue
            table, traj = measure_or_reuse(lab, Path(tmp) / name, progress=False)
            d = run_diagnosis(table, traj, Params())[0]
            best = d.ranked[0] if d.ranked else None
            line = f"{name}: {d.verdict.splitlines()[0][:90]}"
            if best:
                line += (f" | best {best['effect']} error {100 * best['error_before']:.2f} % -> "
                         f"{100 * best['error_after']:.2f} %, dBIC {best['delta_bic']:+.1f}")
            print(line, flush=True)
            if TRUTH.get(name):
                tried += 1
                first += bool(best) and best["effect"] == TRUTH[name]
    own = (time.process_time() - c0) + sum(os.times()[2:4])
    other = max(0.0, busy_cpu_s() - b0 - own)
    print(f"truth ranked first in {first} of {tried} folders with a candidate effect "
          f"({time.perf_counter() - t0:.0f} s; other processes used {other:.0f} CPU s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
