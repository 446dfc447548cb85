"""Fit timing (§6): cubic and quintic fits of 9 noiseless Table 1 profiles per R, at the paper's spacing.

Prints the wall time of each fit (best of 3) next to a same-run baseline: the same fit with the paper-style
shooting solver inside the least-squares loop, timed on one model evaluation and scaled by the number of
evaluations the fit used.  Writes results/fitting.json.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_fitting import synthetic  # noqa: E402

from bidiseg import fitting, model, paper, shooting  # noqa: E402

OUT = Path(__file__).parent / "results"


def main() -> None:
    OUT.mkdir(exist_ok=True)
    rows = []
    for R in (3, 6):
        for kind in ("cubic", "quintic"):
            ds = synthetic(R, kind)
            best = np.inf
            for _ in range(3):
                t0 = time.perf_counter()
                fit = fitting.fit_profiles(ds, flux=kind)
                best = min(best, time.perf_counter() - t0)
            f = model.flux_from_params(kind, fit.params)
            t0 = time.perf_counter()
            for pb, z in zip(fit.points.phibar, fit.points.z):
                shooting.shooting_profile(f, float(pb), z, 100.0, rtol=1e-8)
            t_shoot_eval = time.perf_counter() - t0
            err = max(abs(fit.params[k] / v - 1) for k, v in paper.TABLE1[(R, kind)].items())
            row = {"R": R, "flux": kind, "seconds": best, "nfev": fit.nfev, "max_rel_error_vs_table1": err,
                   "shooting_estimate_seconds": t_shoot_eval * fit.nfev}
            rows.append(row)
            ratio = row["shooting_estimate_seconds"] / best
            print(f"R={R} {kind:8s} fit {best:6.2f} s ({fit.nfev} evaluations), max rel. error vs Table 1 {err:.1e};"
                  f" with shooting inside: ~{row['shooting_estimate_seconds']:.0f} s ({ratio:.0f}x)")
    (OUT / "fitting.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
