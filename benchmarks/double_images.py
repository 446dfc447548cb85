"""How many contacts of the stored runs go through two periodic images of one grain (bidiseg.contacts).

``python benchmarks/double_images.py``

Not a timing: a measurement of the stored configurations, for the "What DEM accuracy costs" page.  LAMMPS carries a
contact's history over by the partner's atom ID at each neighbour-list rebuild, so a grain touching two images of
another gets one history for both contacts (tests/test_contacts.py).  Counted here, per run, over its stored
frames, every grain included but pairs of two base grains (LAMMPS does not compute those): all contacts, the
double-image ones (and how many of them involve a base grain, how many are between two large grains), and the
contacts between two large grains (diameter above sqrt(R) d^s).

Sources: the mini tier's particle snapshots (data/mini/snapshots_R*_theta25.nc, one frame each, R = 6 phibar 0.4
ten), and the deep runs' sample dumps kept in the repository: data/setaside (samples before the window of a
resampled run) and data/inflight (checkpoints), up to ten sample dumps per run, with its base.  Writes
results/double_images.json.
"""

from __future__ import annotations

import json
import tarfile
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

from bidiseg import contacts, dumps
from bidiseg.data import archive_root

OUT = Path(__file__).parent / "results"
MAX_FRAMES = 10
#: the diameter spread of the mini chutes' grains, both species (bidiseg.dem.scene.ParticleSet.poly_l, poly_s)
POLY_L = 0.1


def count(frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]], lengths: tuple[float, float], R: float) -> dict:
    """Totals over frames of (positions, diameters, frozen) in a chute box periodic in x and y; base-base pairs are
    left out (LAMMPS does not compute them: ``neigh_modify exclude group base base``)."""
    tot = {"frames": len(frames), "contacts": 0, "double_image": 0, "double_image_with_base": 0,
           "double_image_large_large": 0, "large_large": 0}
    big = np.sqrt(R)
    for x, d, fz in frames:
        got = contacts.image_contacts(x, d, lengths, frozen=fz)
        tot["contacts"] += got.contacts
        tot["double_image"] += got.n_double
        tot["double_image_with_base"] += int(fz[got.double].any(axis=1).sum())
        tot["double_image_large_large"] += int((d[got.double] > big).all(axis=1).sum())
        large = d > big
        if large.sum() > 1:
            tot["large_large"] += contacts.image_contacts(x[large], d[large], lengths, frozen=fz[large]).contacts
    return tot


def mini_snapshots(root: Path) -> list[dict]:
    out = []
    for path in sorted((root / "mini").glob("snapshots_R*_theta25.nc")):
        with xr.open_dataset(path) as ds:
            R, L = float(ds.attrs["R"]), (float(ds.attrs["Lx"]), float(ds.attrs["Ly"]))
            frames = [(np.c_[ds.x[k], ds.y[k], ds.z[k]].astype(float), ds.d[k].values.astype(float),
                       np.zeros(ds.sizes["particle"], bool))  # the snapshots hold the flowing grains only
                      for k in range(min(MAX_FRAMES, ds.sizes["frame"]))]
            scene = ds.attrs["scene"]
        out.append({"source": f"data/mini/{path.name}", "tier": "mini", "scene": scene, "R": R,
                    "box_dl": [round(v / R, 6) for v in L],
                    "exposed_sides": contacts.exposed_sides(L, contacts.largest_contact(R, POLY_L, POLY_L)),
                    **count(frames, L, R)})
    return out


def _read_bytes(text: bytes):
    """The frames of a dump held in memory (the reader takes a path)."""

    with tempfile.NamedTemporaryFile(suffix=".txt") as fh:
        fh.write(text)
        fh.flush()
        return dumps.read(fh.name)


def deep_dumps(root: Path) -> list[dict]:
    out = []
    for folder in ("setaside", "inflight"):
        for path in sorted((root / folder).glob("chute_*-deep-*.tar.xz")):
            blobs = {}
            with tarfile.open(path) as tar:  # one pass: seeking back in an xz stream decompresses it again
                for member in tar:
                    if member.name == "scene.json" or member.name.startswith("dumps/"):
                        blobs[member.name] = tar.extractfile(member).read()
            samples = sorted(n for n in blobs if n.startswith("dumps/sample_"))[:MAX_FRAMES]
            if not samples:
                continue
            scene = json.loads(blobs["scene.json"])
            base = _read_bytes(blobs["dumps/base.txt"])[0]
            frames = []
            for name in samples:
                fr = _read_bytes(blobs[name])[0]
                frames.append((np.r_[dumps.positions(fr), dumps.positions(base)],
                               np.r_[dumps.diameters(fr), dumps.diameters(base)],
                               np.r_[np.zeros(len(fr), bool), np.ones(len(base), bool)]))
                L = tuple(float(v) for v in fr.box.lengths[:2])
            R = float(scene["particles"]["R"])
            p = scene["particles"]
            reach = contacts.largest_contact(R, p["poly_l"], p["poly_s"], bool(p.get("intruder")))
            out.append({"source": f"data/{folder}/{path.name}", "tier": "deep", "scene": path.name[:-len(".tar.xz")],
                        "R": R, "box_dl": [round(v / R, 6) for v in L],
                        "exposed_sides": contacts.exposed_sides(L, reach),
                        "samples": [n.split("/")[-1] for n in samples], **count(frames, L, R)})
    return out


def main() -> None:
    root = archive_root()
    runs = mini_snapshots(root) + deep_dumps(root)
    for r in runs:
        share = r["double_image"] / r["large_large"] if r["large_large"] else float("nan")
        print(f"{r['scene'][:52]:52s} box {r['box_dl']} d^l: {r['frames']} frames, {r['contacts']} contacts, "
              f"{r['double_image']} double-image ({r['double_image_with_base']} with a base grain, "
              f"{r['double_image_large_large']} large-large), of {r['large_large']} large-large ({share:.1%})")
    OUT.mkdir(exist_ok=True)
    import time

    from bidiseg import __version__

    meta = {"made_by": "benchmarks/double_images.py", "bidiseg_version": __version__,
            "made": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "note": "a count over stored configurations of regenerated runs (bidiseg, LAMMPS), not the paper's data; "
                    "each run names its source file and, for deep runs, the samples counted"}
    tmp = OUT / "double_images.json.tmp"
    tmp.write_text(json.dumps({**meta, "runs": runs, "max_frames": MAX_FRAMES}, indent=1) + "\n")
    tmp.replace(OUT / "double_images.json")


if __name__ == "__main__":
    main()
