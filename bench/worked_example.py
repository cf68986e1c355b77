"""The worked example of docs/worked_example.md, rerun: compare, diagnose, compare again.

On ``sample_media/hidden_1`` (eight throws made with a drag the baseline lacks) it runs, into
a temporary folder (or ``--out``), what the page's commands run (``pipelines.api.compare``,
``pipelines.api.diagnose``, ``pipelines.api.compare`` with the best candidate switched on),
prints what ``kg compare`` and ``kg diagnose`` print, and on the last line the mean RMS relative
error and flagged observables before and after, the best candidate with its parameters and
delta BIC, and the CPU other processes used.

    python3 bench/worked_example.py [--lab sample_media/hidden_1] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the paper's calibrated set, as docs/worked_example.md's calibration.json
PAPER = {"stalk_steel_csf": (0.372, 0.01), "stalk_steel_cr": (0.656, 0.01),
         "stalk_stalk_cr": (0.523, 0.01), "stalk_stalk_csf": (0.393, 0.01),
         "stalk_stalk_crf": (0.072, 0.005), "stalk_steel_crf": (0.144, 0.005)}


def _params(path: Path, effects: dict | None = None) -> Path:
    doc = {"parameters": {k: {"value": v, "uncertainty": u} for k, (v, u) in PAPER.items()}}
    if effects:
        doc["effects"] = effects
    path.write_text(json.dumps(doc, indent=1))
    return path


def run(lab: Path, out: Path) -> str:
    from kgsim.sysload import busy_cpu_s
    from pipelines import api
    from pipelines.comparison import summary_lines
    from pipelines.diagnosis import ranking_lines
    from pipelines.ledger import summary

    b0, c0, t0 = busy_cpu_s(), sum(os.times()[:4]), time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    base = _params(out / "calibration.json")
    c = api.compare(lab, base, out, label="paper calibration", report=False)
    print("\n".join(summary_lines(c, 0.01)))
    tab = c.result.table
    print(tab[tab["quantity"] == "distance_mm"][["condition", "measured_mean", "measured_u",
                                                  "predicted", "predicted_u", "error",
                                                  "rel_error", "z"]].round(4).to_string(index=False))
    d, model, _ = api.diagnose(lab, base, out, report=False)
    print("\n".join(ranking_lines(d, model)))
    best = d.ranked[0] if d.ranked else None
    if best is not None:
        fixed = _params(out / "calibration_fixed.json", {best["effect"]: best["parameters"]})
        c = api.compare(lab, fixed, out, label="+ " + best["effect"], report=False)
        print("\n".join(summary_lines(c, 0.01)))
    led = summary(__import__("pandas").read_csv(out / "ledger.csv"))
    own = sum(os.times()[:4]) - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    first, last = led.iloc[0], led.iloc[-1]
    ps = ",".join(f"{k}={v:.4g}" for k, v in best["parameters"].items()) if best else "-"
    return (f"worked_example lab={lab.name} error_before={100 * first['error']:.2f}% "
            f"flagged_before={int(first['n_flagged'])}/{int(first['n'])} "
            f"best={best['effect'] if best else 'none'}({ps}) "
            f"dBIC={best['delta_bic'] if best else float('nan'):+.1f} "
            f"error_after={100 * last['error']:.2f}% flagged_after={int(last['n_flagged'])} "
            f"status={d.status} wall_s={time.perf_counter() - t0:.0f} other_cpu_s={other:.0f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lab", default=str(ROOT / "sample_media" / "hidden_1"),
                    help="lab folder (default: sample_media/hidden_1)")
    ap.add_argument("--out", default=None, help="keep the outputs here (default: a temporary folder)")
    a = ap.parse_args()
    lab = Path(a.lab)
    if not (lab / "runs.csv").is_file():
        print(f"{lab}: no runs.csv; nothing to run")
        return 0
    if a.out:
        print(run(lab, Path(a.out)))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            print(run(lab, Path(tmp)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
