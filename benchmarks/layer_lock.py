"""Do the §3.1 large-grain layers of a deep pair's two starts hold their heights, and where are they?

``python benchmarks/layer_lock.py``

Not a timing: a measurement of the deep R = 6, phibar = 0.5 pair's sample dumps kept in the repository, for the
"What DEM accuracy costs" page.  The two starts' time-averaged profiles disagree far beyond their noise
(``scripts/pair_look.py``); this asks where their large grains' layers are and whether they hold there.  Per
sample dump: the §3.1 layers (:func:`bidiseg.layers.classify` of that sample's fine, c = 0.2 d^s, profile against its
broad, c = 0.8 d^l, one, below the window's free surface: §3.1's criteria per sample, as figure 5c counts layers over
time), and per layer its large grains (those within d^l / 3 of its height): how many, and in how many lanes across
the slope (:func:`bidiseg.layers.lanes`).  Per start, where its layers are over its samples (:func:`stack`) and
:func:`bidiseg.layers.held_fraction` with a tolerance of d^s between its first and second half of samples (do its
layers hold their place?), against the null of two unrelated stacks of the measured spacing over the same heights,
about 2 d^s / spacing.  The two starts are not compared by held_fraction: their layers lie in different parts of the
depth, so the fraction would restate that (their certificate already does), not test the layers' heights.

Sources: the small-on-top start's samples 0-33, gathered under its earlier key in data/setaside, and its checkpoint
(data/inflight, whose window samples 24-33 are the same dumps, read once), the large-on-top start's checkpointed
samples (data/inflight): every sample dump of the pair in the repository.  Also the certificate the archive would
give the pair now (:func:`certificate_now`: each start's latest window at its checkpoint).  Writes
results/layer_lock.json (atomically), naming each source file, its SHA-256, the samples read and those used.
Regenerated runs still in flight, not the paper's data.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from bidiseg import __version__, layers, steadiness
from bidiseg.data import archive_root
from bidiseg.dem import checkpoint, products
from bidiseg.dem.layout import SAMPLE, dump_files, dump_number
from bidiseg.dem.run import as_if_stopped

OUT = Path(__file__).parent / "results"
#: the pair: initial condition -> its packs, oldest first (data/setaside, then data/inflight)
PAIR = {"small_on_top": ["setaside/chute_R6_phi0.5_th25-deep-507f038c6710dd86.tar.xz",
                         "inflight/chute_R6_phi0.5_th25-deep-2a901f4bec903abc.tar.xz"],
        "large_on_top": ["setaside/chute_R6_phi0.5_th25_largetop-deep-bc3d854899a27652.tar.xz",
                         "inflight/chute_R6_phi0.5_th25_largetop-deep-d05100744e618a49.tar.xz"]}
#: a layer's partner lies within one small diameter (layers are ~d^l + d^s apart)
TOL = 1.0
#: the layers whose heights are followed over time (:func:`bidiseg.layers.stack_drift`): those in at least half the
#: samples of their start
FOLLOWED = 0.5


def unpacked(pack: Path, into: Path) -> Path:
    """A pack's run directory under ``into`` (:func:`bidiseg.dem.checkpoint.unpack`), marked finished with every
    sample dump it holds as its window (the products read finished runs only); a pack with a gap in its samples is
    refused."""
    d = checkpoint.unpack(pack, into)
    idx = [dump_number(f) for f in dump_files(d, SAMPLE)]
    if not idx or idx != list(range(idx[0], idx[-1] + 1)):
        raise RuntimeError(f"{pack.name}: its sample dumps are not one gapless run: {idx}")
    st = json.loads((d / "state.json").read_text())
    st.update(stage="done", samples=idx[-1] + 1, sample_window={"first": idx[0], "last": idx[-1]})
    (d / "state.json").write_text(json.dumps(st))
    return d


def not_seen(seen: dict[int, str], dumps: dict[int, str], rel: str) -> set[int]:
    """The samples of a pack (number -> SHA-256 of its dump) not read from an earlier pack of its start, added to
    ``seen``.  A set-aside pack may hold the window's samples too: the same dumps, byte for byte, read once; a sample
    whose dump differs from the earlier one of its number is refused."""
    clash = sorted(i for i, h in dumps.items() if seen.get(i, h) != h)
    if clash:
        raise RuntimeError(f"{rel}: sample dumps {clash} differ from those of the same number in an earlier pack")
    fresh = set(dumps) - set(seen)
    seen |= dumps
    return fresh


def per_sample(d: Path) -> list[dict]:
    """Each sample of a run directory: its flow time, §3.1 layer heights and the large grains of each layer
    (:func:`bidiseg.dem.products.sample_layers`), as JSON rows."""
    return [{"sample": r["sample"], "t": r["t"], "layers": [float(v) for v in r["layers"].z],
             "per_layer": [{"z": float(zl), "large": n, "lanes": k}
                           for zl, n, k in zip(r["layers"].z, r["large"], r["lanes"])]}
            for r in products.sample_layers(d)]


def stack(frames: list[list[float]]) -> list[dict]:
    """A start's layers over its samples: the heights of all its frames grouped (sorted, a new group where the next
    height is more than TOL above the last), each group's median height, width (a layer that drifted would chain into
    a wide group, or into its neighbour's) and the share of frames with a layer in it."""
    zs = sorted(v for f in frames for v in f)
    groups: list[list[float]] = []
    for v in zs:
        if groups and v - groups[-1][-1] <= TOL:
            groups[-1].append(v)
        else:
            groups.append([v])
    out = []
    for g in groups:
        lo, hi = g[0], g[-1]
        share = np.mean([any(lo <= v <= hi for v in f) for f in frames])
        out.append({"z": float(np.median(g)), "width": float(hi - lo), "share": float(share)})
    return out


def summary(rows: dict[str, list[dict]], R: float) -> dict:
    """Per start: held_fraction between its first and second half of samples, its layers (:func:`stack`), spacing,
    how fast the layers in at least half its samples move (:func:`bidiseg.layers.stack_drift`, d^s per 1000 time
    units, reaching half a spacing) and how its layers' large grains are arranged (the most common (large grains,
    lanes) and its share of layers); and the null of held_fraction (two unrelated stacks of the measured spacing
    over the same heights: 2 TOL / spacing)."""
    z = {ic: [r["layers"] for r in rs] for ic, rs in rows.items()}
    out = {"tol": TOL, "within": {}, "starts": {}}
    for ic, frames in z.items():
        half = len(frames) // 2
        out["within"][ic] = layers.held_fraction(frames[:half], frames[half:], TOL)
        spacing = [s for f in frames for s in np.diff(f) if s <= 1.5 * R + 1e-9]  # successive layers (§3.1 ii)
        every = [pl for r in rows[ic] for pl in r["per_layer"]]
        groups = stack(frames)
        followed = [g["z"] for g in groups if g["share"] >= FOLLOWED]
        drift = layers.stack_drift(frames, [r["t"] for r in rows[ic]], followed, reach=np.median(spacing) / 2)
        out["starts"][ic] = {
            "samples": [rows[ic][0]["sample"], rows[ic][-1]["sample"]], "t": [rows[ic][0]["t"], rows[ic][-1]["t"]],
            "layers_per_sample": float(np.median([len(f) for f in frames])),
            "stack": groups,
            "spacing_median": float(np.median(spacing)),
            "drift_per_1000": {"rate": 1000 * drift["rate"], "se": 1000 * drift["se"],
                               "se_points": 1000 * drift["se_points"], "points": drift["points"],
                               "frames": drift["frames"],
                               "per_centre": [{**c, "rate": 1000 * c["rate"]} for c in drift["per_centre"]]},
            **arrangement(every)}
    sp = np.mean([s["spacing_median"] for s in out["starts"].values()])
    out["null_unrelated"] = 2 * TOL / sp
    return out


def arrangement(per_layer: list[dict]) -> dict:
    """The most common (large grains, lanes) of a start's layers, its share of them, and how many layers there are."""
    kinds: dict[tuple[int, int], int] = {}
    for p in per_layer:
        kinds[(p["large"], p["lanes"])] = kinds.get((p["large"], p["lanes"]), 0) + 1
    (large, n_lanes), count = max(kinds.items(), key=lambda kv: kv[1])
    return {"layers_read": len(per_layer), "commonest": {"large": large, "lanes": n_lanes},
            "commonest_share": count / len(per_layer),
            "kinds": [{"large": a, "lanes": b, "layers": c} for (a, b), c in sorted(kinds.items())]}


def certificate_now(tmp: Path) -> dict:
    """The certificate the archive would give the pair if both starts stopped at their checkpoints: each restored
    from data/inflight (:func:`bidiseg.dem.checkpoint.restore`, which checks its SHA-256), read as if stopped
    (:func:`bidiseg.dem.run.as_if_stopped`: its latest window) and certified by
    :func:`bidiseg.dem.products.two_sided_series`; with each start's :func:`bidiseg.steadiness.certificate_rows` row."""
    dirs = []
    for packs in PAIR.values():
        name = Path(packs[-1]).name.removesuffix(".tar.xz")
        run = tmp / "restored" / name
        if not checkpoint.restore(run):
            raise RuntimeError(f"no checkpoint of {name} in data/inflight")
        dirs.append(as_if_stopped(run, tmp / "stopped"))
    ds = products.two_sided_series(dirs)
    cert = json.loads(ds.attrs["steady_certificate"])[f"{float(ds.phibar[0]):g}"]
    return {"certificate": cert, "starts": {r["start"]: r for r in steadiness.certificate_rows(ds)}}


def main() -> None:
    root = archive_root()
    rows, sources = {}, []
    seen: dict[str, dict[int, str]] = {ic: {} for ic in PAIR}  # start -> sample -> SHA-256 of its dump
    saved = json.loads((checkpoint.inflight_root() / "MANIFEST.json").read_text())  # when each checkpoint was saved
    with tempfile.TemporaryDirectory() as tmp:
        for ic, packs in PAIR.items():
            rows[ic] = []
            for k, rel in enumerate(packs):
                pack = root / rel
                d = unpacked(pack, Path(tmp) / f"{ic}-{k}")  # a start's packs share its run name
                dumps = {dump_number(f): hashlib.sha256(f.read_bytes()).hexdigest() for f in dump_files(d, SAMPLE)}
                fresh = not_seen(seen[ic], dumps, rel)
                got = per_sample(d)
                new = [r for r in got if r["sample"] in fresh]
                rows[ic] += new
                sources.append({"start": ic, "file": f"data/{rel}",
                                "sha256": hashlib.sha256(pack.read_bytes()).hexdigest(),
                                "samples": [got[0]["sample"], got[-1]["sample"]],
                                "samples_used": [new[0]["sample"], new[-1]["sample"]] if new else [],
                                "checkpoint_saved": saved.get(pack.name.removesuffix(".tar.xz"), {}).get("saved")
                                if rel.startswith("inflight/") else None})
        now = certificate_now(Path(tmp))
    for ic, rs in rows.items():
        for r in rs:
            print(f"{ic} sample {r['sample']:3d} t {r['t']:6.0f}: layers at " + " ".join(f"{v:.0f}" for v in r["layers"]))
    s = summary(rows, R=6.0)
    print(json.dumps(s, indent=1))
    c = now["certificate"]
    print(f"certificate now: certified {c['certified']}, chi {c['chi']:.2f}, max |delta phi^s| "
          f"{c['max_abs_delta_phi_s']:.3f}, noise {c['noise']:.4f}")
    meta = {"made_by": "benchmarks/layer_lock.py", "bidiseg_version": __version__,
            "made": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "note": "a measurement of regenerated deep runs still in flight (bidiseg, LAMMPS), not the paper's data; "
                    "each source names its file, SHA-256 and the samples read"}
    OUT.mkdir(exist_ok=True)
    tmp = OUT / "layer_lock.json.tmp"
    tmp.write_text(json.dumps({**meta, "sources": sources, "summary": s, "now": now, "samples": rows}, indent=1) + "\n")
    tmp.replace(OUT / "layer_lock.json")


if __name__ == "__main__":
    main()
