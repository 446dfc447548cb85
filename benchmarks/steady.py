"""Steady solver benchmark: speed ratio to the paper's shooting, and a work-precision diagram.

All 36 Table 1 profiles (4 fluxes x 9 phibar), 201 points each on z in [0, 100].  Error = max |phi - exact|
over the 36 profiles at 10 heights per profile (z/h = 0 ... 1, the surface included), where "exact" is the
independent 40-digit mpmath reference of tests/_reference.py.  Times are wall seconds for all 36 profiles
(201 points), best of 3, measured in this run.  Writes results/steady.{csv,png,json}.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bidiseg import model, paper, shooting, steady  # noqa: E402
from bidiseg.reference import Reference  # noqa: E402

OUT = Path(__file__).parent / "results"
H = 100.0
Z = np.linspace(0, H, 201)
ZETA = np.array([0.0, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 0.999, 0.999999, 1.0])
CASES = [(key, pb) for key in paper.TABLE1 for pb in paper.PHIBARS]


def reference():
    out = {}
    for key in paper.TABLE1:
        ref = Reference(key[1], paper.TABLE1[key], dps=30)
        for pb in paper.PHIBARS:
            phib, _, r_s, _ = ref.base_value(pb)
            out[(key, pb)] = np.array([float(v) for v in ref.phi_at_zeta(ZETA, phib, r_s)])
    return out


def ours(nodes: int, tol: float):
    def run(zs):
        res = {}
        for key in paper.TABLE1:
            solver = steady.Solver(model.flux_from_params(key[1], paper.TABLE1[key]), 0.04, nodes=nodes, tol=tol)
            for pb, prof in zip(paper.PHIBARS, solver.profiles(paper.PHIBARS, [zs] * 9, H)):
                res[(key, pb)] = prof
        return res

    return run


def per_profile(fn):
    def run(zs):
        return {
            (key, pb): fn(model.flux_from_params(key[1], paper.TABLE1[key]), pb, zs) for key, pb in CASES
        }

    return run


def measure(run, ref):
    t_best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        run(Z)
        t_best = min(t_best, time.perf_counter() - t0)
    vals = run(H * ZETA)
    err = max(float(np.max(np.abs(vals[c] - ref[c]))) for c in CASES)
    return t_best, err


def write_csv(rows: list[dict]) -> None:
    with open(OUT / "steady.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["method", "setting", "seconds_36", "max_error"])
        w.writeheader()
        w.writerows(rows)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    print("computing the 30-digit reference for 36 profiles ...", flush=True)
    ref = reference()
    methods = []
    for rtol in (1e-4, 1e-6, 1e-8, 1e-10, 1e-12):
        run = per_profile(lambda f, pb, zs, r=rtol: shooting.shooting_profile(f, pb, zs, H, rtol=r))
        methods.append(("shooting RK45", rtol, run))
    for tol in (1e-3, 1e-5, 1e-8):
        methods.append(("solve_bvp (s)", tol, per_profile(lambda f, pb, zs, t=tol: shooting.bvp_profile(f, pb, zs, H, tol=t))))
    # what a user's loop costs: 36 separate steady.profile calls (solvers cached by flux and D0, issue 17)
    methods.append(("bidiseg profile() loop", "8 nodes, tol 1e-15", per_profile(lambda f, pb, zs: steady.profile(f, pb, zs, H))))
    for nodes, tol in ((2, 1e-4), (3, 1e-7), (4, 1e-10), (8, 1e-15)):
        methods.append(("bidiseg exact", f"{nodes} nodes, tol {tol:g}", ours(nodes, tol)))
    rows = []
    for name, setting, run in methods:
        t, err = measure(run, ref)
        rows.append({"method": name, "setting": str(setting), "seconds_36": t, "max_error": err})
        print(f"{name:16s} {str(setting):22s} {t:9.4f} s   max error {err:.2e}", flush=True)
    best = [r for r in rows if r["method"] == "bidiseg exact"][-1]
    shoot = [r for r in rows if r["method"] == "shooting RK45"]
    # baseline at equal or better accuracy than ours if it reaches it, else its most accurate setting
    eligible = [r for r in shoot if r["max_error"] <= best["max_error"]] or [min(shoot, key=lambda r: r["max_error"])]
    base = min(eligible, key=lambda r: r["seconds_36"])
    ratio = base["seconds_36"] / best["seconds_36"]
    loop = next(r for r in rows if r["method"] == "bidiseg profile() loop")
    summary = {
        "baseline": base,
        "ours": best,
        "speed_ratio": ratio,
        "per_call": loop,
        "per_call_ratio": base["seconds_36"] / loop["seconds_36"],
        "note": "baseline = fastest shooting setting at equal or better accuracy, else the most accurate one "
        "(shooting never reaches ours: it stops at z = h(1 - 1e-6))",
    }
    print(f"\nspeed ratio (shooting {base['setting']}, error {base['max_error']:.1e}) / (bidiseg, error "
          f"{best['max_error']:.1e}) = {ratio:.0f}x; per steady.profile call (error {loop['max_error']:.1e}): "
          f"{summary['per_call_ratio']:.0f}x")
    write_csv(rows)
    (OUT / "steady.json").write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for name, marker in (("shooting RK45", "o"), ("solve_bvp (s)", "s"), ("bidiseg exact", "*"),
                         ("bidiseg profile() loop", "P")):
        rr = [r for r in rows if r["method"] == name]
        ax.loglog([r["seconds_36"] for r in rr], [max(r["max_error"], 1e-17) for r in rr], marker + "-", label=name)
    ax.set_xlabel("wall time for the 36 Table 1 profiles (s)")
    ax.set_ylabel(r"max $|\phi - \phi_\mathrm{exact}|$")
    ax.set_title("Steady solver work-precision")
    ax.legend()
    fig.tight_layout()
    fig.savefig(OUT / "steady.png", dpi=120)


if __name__ == "__main__":
    main()
