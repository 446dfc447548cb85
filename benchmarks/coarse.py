"""Coarse-graining speed: bidiseg.coarse.profile_1d (each particle touches only the grid points within 3c)
against the naive N x M broadcast of (B1), in the same run; and 10^6 particles onto 1000 z points.
Writes results/coarse.json."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import numpy as np
from _timing import best  # noqa: E402

from bidiseg import coarse

OUT = Path(__file__).parent / "results"


def naive(z_i, d_i, sp, Lx, Ly, z, c):
    V = np.pi / 6 * d_i**3
    r = z[None, :] - z_i[:, None]
    k = np.where(np.abs(r) <= 3 * c, np.exp(-0.5 * (r / c) ** 2) / (np.sqrt(2 * np.pi) * c), 0.0)
    return (V * (sp == 0)) @ k / (Lx * Ly), (V * (sp == 1)) @ k / (Lx * Ly)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    rng = np.random.default_rng(0)
    rows = []
    for N, c in ((50_000, 0.2), (50_000, 4.8)):
        z_i = rng.uniform(0, 100, N)
        d_i = rng.uniform(0.9, 1.1, N)
        sp = (rng.random(N) < 0.3).astype(int)
        z = np.linspace(0, 100, 1000)
        ours = coarse.profile_1d(z_i, d_i, sp, 50, 50, z, c)
        ref = naive(z_i, d_i, sp, 50, 50, z, c)
        err = max(np.abs(ours.Phi_s - ref[0]).max(), np.abs(ours.Phi_l - ref[1]).max())
        t_ours = best(lambda: coarse.profile_1d(z_i, d_i, sp, 50, 50, z, c))
        t_naive = best(lambda: naive(z_i, d_i, sp, 50, 50, z, c), n=1)
        rows.append({"N": N, "M": 1000, "c": c, "ours_s": t_ours, "naive_s": t_naive, "ratio": t_naive / t_ours,
                     "max_abs_diff": float(err)})
        print(f"N={N} M=1000 c={c}: ours {t_ours:.4f} s, naive N x M {t_naive:.3f} s, ratio {t_naive / t_ours:.0f}x, "
              f"max diff {err:.1e}")
    N = 1_000_000
    z_i = rng.uniform(0, 100, N)
    d_i = rng.uniform(0.9, 1.1, N)
    sp = (rng.random(N) < 0.3).astype(int)
    z = np.linspace(0, 100, 1000)
    for c in (0.2, 4.8):
        t = best(lambda c=c: coarse.profile_1d(z_i, d_i, sp, 50, 50, z, c))
        rows.append({"N": N, "M": 1000, "c": c, "ours_s": t})
        print(f"N=10^6 M=1000 c={c}: {t:.3f} s")
    (OUT / "coarse.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
