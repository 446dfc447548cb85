"""A first look at a deep pair before it finishes: the certificate the archive would give if both starts stopped now.

    python scripts/pair_look.py RUN PARTNER

RUN and PARTNER are the two starts' run directories (small on top and large on top of one scene), either finished or
still sampling.  A start still sampling is judged on its latest ``n_samples`` samples, as if its window ended at its
last sample (:func:`bidiseg.dem.run.as_if_stopped`: a copy in a temporary directory, marked finished; the run
directory is only read and the worker keeps running).  A finished start keeps its own
window.  The pair then goes through the archive's own code, :func:`bidiseg.dem.products.two_sided_series`, and the
script prints its ``steady_certificate`` (each start's segregation-rate test, chi, max |delta phi^s|, the noise,
``certified``), each start's flow quality and rate test (:func:`bidiseg.steadiness.certificate_rows`), surface phase
(:func:`bidiseg.phase.surface_phase`) and §3.1 large-grain layers (:func:`bidiseg.layers.classify`: its fine,
c = 0.2 d^s, time-averaged profile against its broad one), and where along z their time-averaged samples differ most.

A hand measurement for the sessions' notes, not a product: the window it judges is not the one the worker will stop
on, and a pair that disagrees now may still agree later (both starts are sampled on,
:func:`bidiseg.steadiness.continuation`).
"""

from __future__ import annotations

import json
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from bidiseg import coarse, layers, paper, phase, steadiness
from bidiseg.dem import products
from bidiseg.dem.layout import SAMPLE, dump_files
from bidiseg.dem.run import as_if_stopped


def look(run: Path, partner: Path) -> dict:
    """The pair's certificate and per-start numbers, as :func:`bidiseg.dem.products.two_sided_series` and
    :func:`bidiseg.steadiness.certificate_rows` give them.

    Returns
    -------
    dict
        ``phibar``, ``certificate`` (the series' ``steady_certificate`` of that phibar), ``starts`` (initial
        condition -> its :func:`~bidiseg.steadiness.certificate_rows` row, with ``surface``, ``window`` (first and
        last sample) and ``layers`` (the heights of its §3.1 layers, d^s)) and ``largest`` (the height where the
        starts' time-averaged per-sample phi^s differ most, as the certificate compares them, and the two values).

    Raises
    ------
    SystemExit
        If a start cannot be read as if stopped, or the two runs are not the two starts of one phibar.
    """
    with tempfile.TemporaryDirectory() as tmp:
        try:
            dirs = [as_if_stopped(Path(r), Path(tmp)) for r in (run, partner)]
        except ValueError as err:
            raise SystemExit(str(err)) from None
        infos = {products.run_info(d)[0].flow.initial_condition: d for d in dirs}
        if len(infos) != 2:
            raise SystemExit(f"not a pair: both runs start {sorted(infos)}")
        ds = products.two_sided_series(dirs)
        if ds.sizes["phibar"] != 1:
            raise SystemExit(f"not a pair: phibar {ds.phibar.values.tolist()}")
        fine = {ic: _fine(d) for ic, d in infos.items()}
        windows = {ic: _window(d) for ic, d in infos.items()}
    one = ds.isel(phibar=0)
    pb, R = float(one.phibar), float(ds.attrs["R"])
    z = one.z.values
    starts = {}
    for row in steadiness.certificate_rows(ds):
        ic = row["start"]
        broad = one.phi_s_ic.sel(initial_condition=ic).values
        found = layers.of_chute_profile(*fine[ic], z, broad, row["h"], d_l=R).z  # below the surface, as cgscan's
        starts[ic] = row | {"surface": phase.surface_phase(broad), "window": windows[ic],
                            "layers": [float(v) for v in found]}
    with warnings.catch_warnings():  # heights above a start's surface have no sample
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = {ic: np.nanmean(one.phi_s_samples.sel(initial_condition=ic).values, axis=0) for ic in starts}
    diff = np.abs(mean["large_on_top"] - mean["small_on_top"])
    k = int(np.nanargmax(diff))
    largest = {"z": float(z[k]), **{ic: float(m[k]) for ic, m in mean.items()}}
    cert = json.loads(ds.attrs["steady_certificate"])[f"{pb:g}"]
    return {"phibar": pb, "certificate": cert, "starts": starts, "largest": largest}


def _fine(d: Path) -> tuple[np.ndarray, np.ndarray]:
    """(z, phi^s) of a finished run's window time-averaged at the fine width c = 0.2 d^s, as
    :func:`bidiseg.dem.products.cgscan` averages it."""
    sp = products.sampled_profiles(d, c=paper.C_FINE)
    return np.asarray(sp["z"]), coarse.time_average(sp["profiles"]).phi_s


def _window(d: Path) -> tuple[int, int]:
    """The first and last sample of a (finished or as-if-stopped) run's window."""
    st = json.loads((d / "state.json").read_text())
    if st.get("sample_window") is None:  # not resampled: every sample dump is its window
        return 0, len(dump_files(d, SAMPLE)) - 1
    return int(st["sample_window"]["first"]), int(st["samples"]) - 1


def report(r: dict) -> str:
    """:func:`look` in words."""
    c = r["certificate"]
    lines = [f"phibar {r['phibar']:g}: certified {c['certified']}; chi {c.get('chi', np.nan):.2f} "
             f"(<= {c.get('k_sigma', steadiness.K_SIGMA):g}), max |delta phi^s| {c.get('max_abs_delta_phi_s', np.nan):.3f}, "
             f"noise {c.get('noise', np.nan):.4f}"]
    for ic, s in r["starts"].items():
        lines.append(f"  {ic}: samples {s['window'][0]}-{s['window'][1]}; rate test {s['rate_test']} "
                     f"(mean u {s['u_drift_%']:+.1f} %, large COM {s['com_drift']:+.2f} d^s, 99 % half-width "
                     f"{s['com_99']:.2f}); h {s['h']:.1f} d^s, bulk Phi {s['bulk_Phi']:.3f}, slip {s['slip']:.3f}, "
                     f"{s['n_large']:.0f} large grains, {s['surface']} surface; " + _layer_text(s["layers"]))
    g = r["largest"]
    lines.append(f"  largest difference of the samples' mean phi^s at z {g['z']:.1f} d^s: " + ", ".join(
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
