"""A first look at a deep pair before it finishes: the certificate the archive would give if both starts stopped now.

    python scripts/pair_look.py RUN PARTNER

RUN and PARTNER are the two starts' run directories (small on top and large on top of one scene), either finished or
still sampling.  A start still sampling is judged on its latest ``n_samples`` samples, as if its window ended at its
last sample: its scene, state and provenance, its base dump and those sample dumps are copied to a temporary
directory marked finished (the run directory is only read; the worker keeps running).  A finished start keeps its own
window.  The pair then goes through the archive's own code, :func:`bidiseg.dem.products.two_sided_series`, and the
script prints its ``steady_certificate`` (each start's segregation-rate test, chi, max |delta phi^s|, the noise,
``certified``), each start's flow quality, surface phase (:func:`bidiseg.phase.surface_phase`) and §3.1 large-grain
layers (:func:`bidiseg.layers.of_steady_run`, on the fine profile of its ``cgscan``, as figures 12 and 19 find them),
and where along z their mean profiles differ most.

A hand measurement for the sessions' notes, not a product: the window it judges is not the one the worker will stop
on, and a pair that disagrees now may still agree later (both starts are sampled on,
:func:`bidiseg.steadiness.continuation`).
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from bidiseg import layers, phase, steadiness
from bidiseg.dem import products
from bidiseg.dem.layout import SAMPLE, base_file, dump_file, dump_files
from bidiseg.dem.scene import Scene

META = ("scene.json", "provenance.json")


def as_if_stopped(run_dir: Path, into: Path) -> Path:
    """``run_dir`` itself when finished; else a copy under ``into`` holding what its products would read had it stopped
    at its last sample, with its latest ``n_samples`` samples as the window."""
    st = json.loads((run_dir / "state.json").read_text())
    if st.get("stage") == "done":
        return run_dir
    n = Scene.from_spec(json.loads((run_dir / "scene.json").read_text())).outputs.n_samples
    taken = int(st.get("samples", 0))
    if st.get("stage") != "sample" or taken < n:
        raise SystemExit(f"{run_dir.name}: stage {st.get('stage')!r}, {taken} samples: a start needs {n} samples "
                         "to be looked at")
    d = into / run_dir.name
    (d / "dumps").mkdir(parents=True)
    for name in META:
        shutil.copy2(run_dir / name, d / name)
    shutil.copy2(base_file(run_dir), base_file(d))
    first = taken - n
    for i in range(first, taken):
        shutil.copy2(dump_file(run_dir, SAMPLE, i), dump_file(d, SAMPLE, i))
    st["stage"] = "done"
    st["sample_window"] = dict(st.get("sample_window") or {}, first=first, last=taken - 1)
    (d / "state.json").write_text(json.dumps(st))
    return d


def look(run: Path, partner: Path) -> dict:
    """The pair's certificate and per-start numbers, as :func:`bidiseg.dem.products.two_sided_series` gives them.

    Returns
    -------
    dict
        ``phibar``, ``certificate`` (the series' ``steady_certificate`` of that phibar), ``starts`` (initial
        condition -> ``h``, ``bulk_Phi``, ``slip``, ``n_large``, ``surface``, ``window`` (first and last sample),
        ``layers`` (the heights of its §3.1 layers, d^s)) and
        ``largest`` (the height of the largest |delta phi^s| between the starts' mean profiles, and the two values
        there).
    """
    with tempfile.TemporaryDirectory() as tmp:
        dirs = [as_if_stopped(Path(r), Path(tmp)) for r in (run, partner)]
        windows = {products.run_info(d)[0].flow.initial_condition: _window(d) for d in dirs}
        ds = products.two_sided_series(dirs)
        found = {products.run_info(d)[0].flow.initial_condition: _layers(d) for d in dirs}
    if ds.sizes["phibar"] != 1 or len(windows) != 2:
        raise SystemExit(f"not a pair: phibar {ds.phibar.values.tolist()}, starts {sorted(windows)}")
    one = ds.isel(phibar=0)
    pb = float(one.phibar)
    starts = {}
    for ic in windows:
        s = one.sel(initial_condition=ic)
        starts[ic] = {k: float(s[f"{k}_ic"]) for k in ("h", "bulk_Phi", "slip", "n_large")}
        starts[ic].update(surface=phase.surface_phase(s.phi_s_ic.values), window=windows[ic], layers=found[ic])
    diff = np.abs(one.phi_s_ic.sel(initial_condition="large_on_top").values
                  - one.phi_s_ic.sel(initial_condition="small_on_top").values)
    k = int(np.nanargmax(diff))
    largest = {"z": float(one.z[k]), **{ic: float(one.phi_s_ic.sel(initial_condition=ic)[k]) for ic in windows}}
    cert = json.loads(ds.attrs["steady_certificate"])[f"{pb:g}"]
    return {"phibar": pb, "certificate": cert, "starts": starts, "largest": largest}


def _layers(d: Path) -> list[float]:
    """Heights (d^s above the base top) of a finished run's §3.1 large-grain layers in its window."""
    one = products.series([d])
    return [float(z) for z in layers.of_steady_run(products.cgscan([d]), one, float(one.phibar[0])).z]


def _window(d: Path) -> tuple[int, int]:
    """The first and last sample of a (finished or as-if-stopped) run's window."""
    st = json.loads((d / "state.json").read_text())
    if st.get("sample_window") is None:  # not resampled: every sample dump is its window
        return 0, len(dump_files(d, SAMPLE)) - 1
    return int(st["sample_window"]["first"]), int(st["samples"]) - 1


def report(r: dict) -> str:
    """:func:`look` in words."""
    c = r["certificate"]
    lines = [f"phibar {r['phibar']:g}: certified {c['certified']}; chi {c.get('chi', float('nan')):.2f} "
             f"(<= {c.get('k_sigma', steadiness.K_SIGMA):g}), max |delta phi^s| {c.get('max_abs_delta_phi_s', np.nan):.3f}, "
             f"noise {c.get('noise', np.nan):.4f}"]
    for ic, s in r["starts"].items():
        rt = c.get("rate_tests", {}).get(ic, {})
        lines.append(f"  {ic}: samples {s['window'][0]}-{s['window'][1]}; rate test steady {rt.get('steady')} "
                     f"(mean u {100 * rt.get('u_drift', np.nan):+.1f} %, large COM {rt.get('com_drift', np.nan):+.2f} "
                     f"+- {rt.get('com_noise', np.nan):.2f} d^s); h {s['h']:.1f} d^s, bulk Phi {s['bulk_Phi']:.3f}, "
                     f"slip {s['slip']:.3f}, {s['n_large']:.0f} large grains, {s['surface']} surface; "
                     + _layer_text(s["layers"]))
    g = r["largest"]
    lines.append(f"  largest |delta phi^s| at z {g['z']:.1f} d^s: " + ", ".join(
        f"{ic} {v:.3f}" for ic, v in g.items() if ic != "z"))
    return "\n".join(lines)


def _layer_text(zs: list[float]) -> str:
    """A start's §3.1 layers in words."""
    if not zs:
        return "no layers"
    return f"{len(zs)} layers at z " + ", ".join(f"{z:.1f}" for z in zs)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    print(report(look(Path(sys.argv[1]), Path(sys.argv[2]))))
