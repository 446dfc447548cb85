"""DEM throughput against the neighbour skin and the co-moving frame, on a flowing deep state, ratios in the same run.

``python benchmarks/dem_skin.py [RUN_DIR] [--steps N] [--repeats K] [--skins 0.3 0.45 0.6 0.8] [--frames 0 0.8]``

RUN_DIR is a run directory in its flow stage (default: the first deep chute checkpoint of data/inflight, unpacked
into a temporary directory).  Each skin resumes the same restart file, runs N steps of the flow stage and reports
atom-steps per CPU second of the process (single-threaded LAMMPS: the time it got, whatever else holds the cores)
and the number of neighbour-list builds (LAMMPS' own count); the skins are interleaved K times and each takes its
best.  The ratio is against
:data:`bidiseg.dem.deck.DEFAULT_SKIN` in the lab frame.  Each frame (a fraction of the mean flow velocity, 0 = the
lab; :data:`bidiseg.dem.deck.CO_MOVING`) is timed at every skin: its steps are the lab frame's, to rounding
(tests/test_dem.py), only the number of list builds changes.  The dynamics do not depend on the skin (the lists hold
every pair within cutoff + skin), only the cost.  Writes results/dem_skin.json.  Needs the DEM extra (LAMMPS).
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
import time
from pathlib import Path

from bidiseg.dem import checkpoint, deck
from bidiseg.dem.engine import preload_mpi
from bidiseg.dem.scene import Scene

OUT = Path(__file__).parent / "results"


def default_run(tmp: Path) -> Path:
    """Unpack the first deep chute checkpoint of data/inflight that is in its flow or sample stage."""
    src = checkpoint.inflight_root()
    man = json.loads((src / "MANIFEST.json").read_text()) if (src / "MANIFEST.json").exists() else {}
    for name, entry in sorted(man.items()):
        if "-deep-" in name and name.startswith("chute_") and entry["stage"] in ("flow", "sample"):
            run = tmp / name
            checkpoint.restore(run, src)
            return run
    raise SystemExit(f"no deep chute checkpoint in its flow stage in {src}: pass a RUN_DIR")


def time_skin(run: Path, skin: float, steps: int, log: Path, frame: float = 0.0) -> tuple[float, int]:
    """CPU time of ``steps`` flow steps from the run's restart with neighbour skin ``skin``, in the frame moving at
    ``frame`` times the mean flow velocity (0: the lab), and the list builds."""
    from lammps import lammps

    scene = Scene.from_spec(json.loads((run / "scene.json").read_text()))
    state = json.loads((run / "state.json").read_text())
    lmp = lammps(cmdargs=["-log", str(log), "-screen", "none", "-nocite"])
    try:
        old = deck.NEIGHBOR_SKIN.copy()
        deck.NEIGHBOR_SKIN[scene.tier] = skin
        try:
            cmds = deck.setup_commands(scene, None, str(run / "restart.bin"))
        finally:
            deck.NEIGHBOR_SKIN.clear()
            deck.NEIGHBOR_SKIN.update(old)
        for c in cmds + scene.flow.groups(state["n_base"]) + scene.flow.flow_commands(scene, fresh=False):
            lmp.command(c)
        V = frame * float(lmp.extract_variable("vx"))
        into = scene.flow.frame_commands(scene, V, True) if V > 0 else []
        for c in into:
            lmp.command(c)
        t0 = time.process_time()
        lmp.command(f"run {steps}")
        wall = time.process_time() - t0
    finally:
        lmp.close()
    builds = re.findall(r"Neighbor list builds = (\d+)", log.read_text())
    return wall, int(builds[-1]) if builds else -1


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", nargs="?", type=Path)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--skins", type=float, nargs="+", default=[deck.DEFAULT_SKIN, 0.45, 0.6, 0.8])
    ap.add_argument("--frames", type=float, nargs="+", default=[0.0, 0.8])
    a = ap.parse_args()
    preload_mpi()
    OUT.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run = a.run or default_run(tmp)
        n_atoms = json.loads((run / "state.json").read_text())["n_atoms"]
        best: dict[tuple[float, float], tuple[float, int]] = {}
        for _ in range(a.repeats):
            for key in [(s, f) for f in a.frames for s in a.skins]:
                wall, builds = time_skin(run, key[0], a.steps, tmp / "log.lammps", frame=key[1])
                if key not in best or wall < best[key][0]:
                    best[key] = (wall, builds)
    ref = (deck.DEFAULT_SKIN, 0.0) if (deck.DEFAULT_SKIN, 0.0) in best else next(iter(best))
    base = best[ref][0]
    rows = [{"skin": s, "frame": f, "cpu_seconds": w, "neighbor_builds": b, "steps": a.steps,
             "M_atom_steps_per_s": n_atoms * a.steps / w / 1e6, "speedup_vs_default": base / w}
            for (s, f), (w, b) in sorted(best.items())]
    for r in rows:
        print(f"skin {r['skin']:.2f}, frame {r['frame']:.2f}: {r['M_atom_steps_per_s']:.3f} M atom-steps per CPU s, "
              f"{r['neighbor_builds']} builds in {a.steps} steps, x{r['speedup_vs_default']:.2f} against skin "
              f"{ref[0]} in the lab")
    out = {"run": run.name, "n_atoms": n_atoms, "baseline": {"skin": ref[0], "frame": ref[1]}, "rows": rows}
    (OUT / "dem_skin.json").write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
