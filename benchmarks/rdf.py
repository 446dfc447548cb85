"""g(r) speed: bidiseg.rdf.compute against freud.density.RDF on the same periodic and sheared boxes, same run.
Writes results/rdf.json."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import freud
import numpy as np
from _timing import best  # noqa: E402

from bidiseg import rdf

OUT = Path(__file__).parent / "results"


def main() -> None:
    OUT.mkdir(exist_ok=True)
    rng = np.random.default_rng(0)
    rows = []
    L, r_max = 40.0, 10.0
    for N in (2000, 8000):
        for xz in (0.0, 13.0):
            H = np.array([[L, 0, 0], [0, L, 0], [xz, 0, L]])
            pos = rng.random((N, 3)) @ H
            box = {"Lx": L, "Ly": L, "Lz": L, "xz": xz}
            fb = freud.box.Box(L, L, L, xz=xz / L)
            fr = freud.density.RDF(bins=int(r_max / 0.01), r_max=r_max, normalization_mode="finite_size")
            wrapped = fb.wrap(pos)
            t_ours = best(lambda: rdf.compute(pos, box, r_max=r_max, dr=0.01), n=5)
            t_freud = best(lambda: fr.compute((fb, wrapped)), n=5)
            rows.append({"N": N, "xz": xz, "ours_s": t_ours, "freud_s": t_freud,
                         "ratio_ours_over_freud": t_ours / t_freud})
            print(f"N={N} xz={xz}: ours {t_ours:.4f} s, freud {t_freud:.4f} s, ours/freud = {t_ours / t_freud:.2f}")
    (OUT / "rdf.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
