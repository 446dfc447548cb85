"""Does a deep run's phi^s move while its velocity creeps?  A hand measurement on run directories (not the archive).

    python scripts/window_drift.py RUN FIRST [OTHER_RUN]

RUN is a run directory, or its dumps packed as in data/setaside/<run>.tar.xz.  The script reads every sample dump
of RUN from sample FIRST on (a resampled run's set-aside samples included) and compares its first and last 10
samples: mean velocity, large-grain centre of mass, and phi^s by the certificate's ``steadiness.agreement``.  It
then gives the RMS distance of each window's mean profile, and of OTHER_RUN's window, from Table 1's cubic models
of R = 3 and 6 on the archived series' grid (``data/deep/profiles_R<R>_theta<theta>.nc``, which it needs).  A
window's profile here is the mean of its samples' phi^s, not the archive's ratio of time-averaged volume fractions
(``coarse.time_average``), so these RMS values are close to, not equal to, the ledger's (the R = 3 pair's series:
0.1476 in the ledger, 0.148 for each start here).
Session 16 ran it on the R = 3, phibar = 0.5 pair and the R = 6 small-on-top start (the table in data/README.md),
from the repository alone (FIRST must begin a gapless run of samples; the packs lack R = 3 large-on-top 7-13 and
small-on-top 5):

    python scripts/window_drift.py data/setaside/chute_R3_phi0.5_th25_largetop-deep-390515d92315488a.tar.xz 14 \
        data/setaside/chute_R3_phi0.5_th25-deep-042a757fccbcf8d4.tar.xz      (and FIRST 24)
    python scripts/window_drift.py data/setaside/chute_R3_phi0.5_th25-deep-042a757fccbcf8d4.tar.xz 6
    python scripts/window_drift.py data/setaside/chute_R6_phi0.5_th25-deep-507f038c6710dd86.tar.xz 0    (and 14)
"""

import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

from bidiseg import fitting, model, paper, steadiness
from bidiseg.dem import checkpoint, products

REPO = Path(__file__).resolve().parents[1]


def samples_from(run_dir: Path, first: int | None) -> dict:
    """The run's sampled profiles from sample ``first`` on (None: its products' own window)."""
    return products.sampled_profiles(run_dir, first=first)


def unpacked(run: str, into: Path) -> Path:
    """A run directory: ``run`` itself, or a data/setaside pack unpacked under ``into``
    (:func:`bidiseg.dem.checkpoint.unpack`)."""
    return checkpoint.unpack(Path(run), into) if run.endswith(".tar.xz") else Path(run)


def main(run: str, first: str, other: str | None = None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        report(unpacked(run, Path(tmp)), int(first), other and unpacked(other, Path(tmp)))


def report(run_dir: Path, first: int, other: Path | None) -> None:
    """Print the comparison (module docstring)."""
    p = samples_from(run_dir, first)
    phi, t, u, zc = (np.array([pr.phi_s for pr in p["profiles"]]), np.asarray(p["t"]), np.asarray(p["u_mean"]),
                     np.asarray(p["z_com"]))
    if len(phi) < 20:
        sys.exit(f"{run_dir.name}: {len(phi)} samples from {first} on; two disjoint windows of 10 need 20")
    a, b = slice(0, 10), slice(len(phi) - 10, len(phi))
    ok = np.all(np.isfinite(phi), axis=0)
    g = steadiness.agreement(phi[a][:, ok], phi[b][:, ok])
    print(f"first window t {t[a][0]:g}-{t[a][-1]:g}: u {u[a].mean():.2f}, COM {zc[a].mean():.2f} d^s; "
          f"last t {t[b][0]:g}-{t[b][-1]:g}: u {u[b].mean():.2f} ({100 * (u[b].mean() / u[a].mean() - 1):+.2f} %), "
          f"COM {zc[b].mean():.2f} d^s")
    print(f"phi^s first vs last window: chi {g.chi:.2f}, max {g.max_abs_diff:.4f}, rms {g.rms_diff:.4f}, "
          f"noise {g.noise:.4f}")
    sc = p["scene"]
    ds = xr.open_dataset(REPO / "data" / "deep" / f"profiles_R{sc.particles.R:g}_theta{sc.flow.theta:g}.nc").sel(
        phibar=[sc.particles.phibar])
    curves = {f"R{R} cubic": fitting.model_on(ds, model.flux_from_params("cubic", paper.TABLE1[(R, "cubic")]))[0]
              for R in (3, 6)}
    profiles = {"first window": (np.nanmean(phi[a], 0), p["z"]), "last window": (np.nanmean(phi[b], 0), p["z"])}
    if other:
        q = samples_from(other, None)
        profiles["other run"] = (np.nanmean([pr.phi_s for pr in q["profiles"]], 0), q["z"])
    for name, (prof, z) in profiles.items():
        on = np.interp(ds.z.values, z, prof, left=np.nan, right=np.nan)
        print(f"{name}: RMS from " + ", ".join(f"{k} {fitting.rms(c, on):.4f}" for k, c in curves.items()))


if __name__ == "__main__":
    main(*sys.argv[1:])
