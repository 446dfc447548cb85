"""Command line: ``bidiseg regenerate SCENE --tier T``, ``bidiseg scenes``, ``bidiseg data ...``, and for your own
LAMMPS dumps ``bidiseg cg DUMP... --out FILE.nc`` then ``bidiseg fit FILE.nc --flux cubic``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from . import paper
from .dem.checkpoint import CheckpointError  # stdlib only: keeps `--help` light
from .dem.layout import DUMPS

__all__ = ["main", "UserError", "TIER_NAMES"]

#: the fidelity tiers (bidiseg.dem.catalogue.TIERS), listed here so that `--help` needs no LAMMPS import
TIER_NAMES = ("smoke", "mini", "midi", "laptop", "paper", "deep")


class UserError(Exception):
    """A mistake in the command line: printed as one line, exit status 2."""


def _positive(text: str) -> int:
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def _regenerate(a: argparse.Namespace) -> int:
    from .dem.catalogue import catalogue
    from .dem.run import regenerate

    cat = catalogue(a.tier)
    if a.scene not in cat:
        print(f"unknown scene {a.scene!r}; `bidiseg scenes --tier {a.tier}` lists them", file=sys.stderr)
        return 2
    d = regenerate(cat[a.scene], Path(a.root), ranks=a.ranks, threads=a.threads, progress=not a.quiet,
                   max_seconds=a.max_seconds, launcher=a.launcher)
    print(d)
    if a.products:
        from .dem.products import make_products

        for p in make_products(d):
            print(p)
    return 0


def _scenes(a: argparse.Namespace) -> int:
    from .dem.catalogue import catalogue

    for name, sc in catalogue(a.tier).items():
        print(f"{name:32s} {sc.key()}")
    return 0


def _checkpoint(a: argparse.Namespace) -> int:
    from .dem import checkpoint

    runs = Path(a.runs)
    if not runs.is_dir() and a.action == "save":
        raise UserError(f"--runs {runs}: no such directory")
    done = checkpoint.save(runs, a.to) if a.action == "save" else checkpoint.restore_all(runs, a.to)
    for p in done:
        print(p)
    print(f"{len(done)} run(s) {'checkpointed' if a.action == 'save' else 'restored'}")
    return 0


def _plan(a: argparse.Namespace) -> int:
    from . import graph

    print(f"plan for {' '.join(a.figs)} at tier {a.tier}:")
    print(graph.format_plan(graph.plan(a.figs, a.tier, runs=Path(a.runs)), a.tier))
    return 0


def _build(a: argparse.Namespace) -> int:
    from . import graph
    from .dem.engine import resolve_launcher

    if a.emit_jobs is not None:
        return _emit_jobs(a)
    for opt, val in (("--scheduler", a.scheduler), ("--force", a.force or None)):
        if val is not None:
            raise UserError(f"{opt} needs --emit-jobs DIR")
    launcher = resolve_launcher(a.launcher)  # a bad template fails now, not after the first scene

    def runner(sc, runs):
        from .dem.run import regenerate

        return regenerate(sc, runs, ranks=a.ranks, threads=a.threads, launcher=launcher)

    for line in graph.build(a.figs, a.tier, runs=Path(a.runs), runner=runner):
        print(line)
    return 0


def _emit_jobs(a: argparse.Namespace) -> int:
    """``build --emit-jobs DIR``: write the batch scripts (bidiseg.jobs) and list them."""
    from . import jobs

    scheduler = a.scheduler or "slurm"
    paths = jobs.emit(a.figs, a.tier, Path(a.emit_jobs), runs=Path(a.runs), ranks=a.ranks, threads=a.threads,
                      launcher=a.launcher, scheduler=scheduler, force=a.force)
    n = len(paths) - 2
    print(f"{paths[0].parent} ({scheduler}): {n} scene job(s), the archive step and submit.sh")
    for p in paths:
        print(f"  {p.stat().st_size:6d}  {p.name}")
    print(f"submit with: {'bash ' if scheduler == 'sh' else ''}{paths[-1]}")
    return 0


def _status(a: argparse.Namespace) -> int:
    from .dem.run import inflight_status, status

    if a.inflight:
        rows = inflight_status()
        where = "the checkpoints in data/inflight"
    else:
        runs = Path(a.runs)
        if not runs.is_dir():
            raise UserError(f"--runs {runs}: no such directory")
        rows, where = status(runs), str(runs)
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    if a.markdown:
        print(_status_markdown(rows))
        return 0
    for r in rows:
        if "tier" not in r:
            print(f"{r['run']}: {r['stage']}")
            continue
        t = "-" if r["t"] is None else f"{r['t']:.0f}"
        flow = "" if r["u"] is None else f", mean u {r['u']:.1f}, large-grain COM {r['z_com']:.1f}"
        if r.get("u_from") and flow:
            flow += f" ({r['u_from']})"
        steady = "" if r["steady_at"] is None else f", steady at {r['steady_at']:.0f}"
        test = r["steady_test"]
        if test is not None:
            steady += (f"; steady test: velocity {100 * test['dv_rel']:.1f} % (<= {100 * test['rel_velocity']:g}), "
                       f"large COM {test['dcom_dl']:.2f} d^l (<= {test['com']:g})")
        if r.get("sample_window") is not None:
            steady += "; " + _window_text(r)
        print(f"{r['run']}: {r['stage']}, t = {t} of <= {r['t_bound']:.0f}, samples {r['samples']}/{r['n_samples']}, "
              f"wall {r['wall'] / 3600:.2f} h{flow}{steady}{_time_left(r)}{_projection(None if a.inflight else runs / r['run'])}")
    print(f"{len(rows)} run(s) under {where}")
    return 0


def _projection(d: Path | None) -> str:
    """'; projected ...' for a local run still sampling under resampling (:func:`bidiseg.dem.run.projected_end`),
    else '' (and for a checkpoint, ``d`` None: its dumps are packed)."""
    from .dem.run import projected_end

    if d is None or not (d / DUMPS).is_dir():
        return ""
    p = projected_end(d)
    if p is None:
        return ""
    if "why" in p:
        return f"; no projection from its samples: {p['why']}"
    lo, mid, hi = p["t_stop"]
    head = f"; projected from its samples (u -> {p['u_inf']:.1f}, tau {p['tau']:.0f}): "
    if not p["stopped"]:
        return head + "no stop before its bound"
    return (head + f"stops near flow t {mid:.0f} ({lo:.0f}-{hi:.0f}, {100 * p['stopped']:.0f} % of trials before "
            f"the bound), ~{p['hours']:.1f} h after its last sample")


def _window_text(r: dict) -> str:
    """A resampling run's last judgement of its latest samples (a :func:`bidiseg.dem.run.status` row), in words."""
    from .steadiness import held_by

    win = r["sample_window"]
    last = win.get("last", win["first"] + r["n_samples"] - 1)  # records before "last" was kept: one window long
    verdict = "level" if win["steady"] else ("at the bound" if win["bound"] else "sampling on")
    if not win["steady"]:
        verdict += "".join(f"; {part}: {why}" for part, why in held_by(win, last - win["first"] + 1).items())
    if r.get("stage") == "sample" and r.get("min_samples", 0) > r["samples"]:  # a pair sampled on: not judged yet
        verdict += f" (judged last; sampling on to {r['min_samples']} samples)"
    se = win.get("u_noise", float("nan"))
    u = f"{100 * win['u_drift']:+.1f}" + (f" +- {100 * se:.1f}" if math.isfinite(se) else "")
    return (f"samples {win['first']}-{last}: mean u drifts {u} %, large COM "
            f"{win['com_drift']:+.2f} +- {win['com_noise']:.2f} d^s: {verdict}")


def _time_left(r: dict) -> str:
    """'; at N time units per wall hour: done in a-b h' for a run with a rate, else ''."""
    from .dem.run import run_time_left

    left = run_time_left(r)
    if left is None:
        return ""
    return f"; at {r['rate'] * 3600:.0f} time units per wall hour: done in {left[0]:.1f}-{left[1]:.1f} h"


def _status_markdown(rows: list[dict]) -> str:
    """The unfinished runs of :func:`bidiseg.dem.run.status` rows as a Markdown table (for data/README)."""
    out = ["| run | tier | stage | simulated t (of its bound) | samples | wall (s) | atom-steps (G) | "
           "last mean u, large-grain COM | steady test (velocity, COM), or the samples' |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if r.get("stage") == "done" or "tier" not in r:
            continue
        t = "-" if r["t"] is None else f"{r['t']:.0f}"
        flow = "-" if r["u"] is None else f"{r['u']:.1f}, {r['z_com']:.1f} d^s"
        if r.get("u_from") and r["u"] is not None:
            flow += f" ({r['u_from']})"
        test = r["steady_test"]
        ts = "-" if test is None else f"{100 * test['dv_rel']:.1f} % (<= {100 * test['rel_velocity']:g}), " \
                                      f"{test['dcom_dl']:.2f} d^l (<= {test['com']:g})"
        if r.get("sample_window") is not None:
            ts = _window_text(r).replace("|", "\\|")  # "|drift|" would end the table's cell
        work = "-" if not (r["t"] and r.get("n_atoms") and r.get("dt")) else f"{r['n_atoms'] * r['t'] / r['dt'] / 1e9:.1f}"
        out.append(f"| `{r['run'].rsplit('-', 2)[0]}` | {r['tier']} | {r['stage']} | {t} (<= {r['t_bound']:.0f}) | "
                   f"{r['samples']} of {r['n_samples']} | {r['wall']:,.0f} | {work} | {flow} | {ts} |")
    return "\n".join(out)


def _archive(a: argparse.Namespace) -> int:
    from . import graph

    for line in graph.archive_finished(a.tier, Path(a.runs)):
        print(line)
    return 0


def _certify(a: argparse.Namespace) -> int:
    """``certify``: each archived two-sided phibar's certificate and what the pair rule asks of it."""
    import xarray as xr

    from . import data, steadiness

    files = sorted((data.archive_root() / a.tier).glob("profiles_*.nc"))
    n = 0
    for f in files:
        with xr.open_dataset(f) as ds:
            if "initial_condition" not in ds.dims:
                continue
            rows = steadiness.continuation_rows(ds)
        for row in rows:
            n += 1
            print(f"{f.name} phibar {row['phibar']:g}: {'certified' if row['certified'] else 'NOT certified'}, "
                  f"sampled on {row['rounds']} time(s): {row['note']}")
            for name, m in row["min_samples"].items():
                print(f"    catalogue.CONTINUED[{a.tier!r}, {name!r}] = {m}")
    if not n:
        print(f"no two-sided profiles series archived at tier {a.tier}")
    return 0


def _claims(a: argparse.Namespace) -> int:
    from . import claims

    verdicts = claims.evaluate(a.tier)
    if a.json:
        print(json.dumps([v.to_json() for v in verdicts], indent=1))
        return 0
    for v in verdicts:
        print(f"{v.status:15s} {v.id:40s} {json.dumps(v.measured)[:80]}")
        if v.reason:
            print(f"{'':15s}   {v.reason[:150]}")
    print(f"tier {a.tier}: " + ", ".join(f"{n} {s}" for s, n in claims.counts(verdicts).items()))
    return 0


def _data(a: argparse.Namespace) -> int:
    from . import data

    if a.action == "list":
        reg = data.Registry(data.archive_root())
        for e in reg.entries():
            print(f"{e['file']:40s} {e['dataset']:10s} {e['source']:12s} {json.dumps(e['selectors'])}")
        print(f"(shipped archive: {reg.root}; cache: {data.zenodo.cache_dir()}; Zenodo doi:{data.zenodo.DOI})")
    elif a.action == "verify":
        bad = 0
        for f, ok in data.verify():
            print(("ok   " if ok else "BAD  ") + f)
            bad += not ok
        return 1 if bad else 0
    elif a.action == "fetch":
        print(data.zenodo.fetch(a.name))
    elif a.action == "export":
        if not a.name or not a.to:
            raise UserError("data export needs NAME and --to FILE.csv|FILE.nc")
        to = Path(a.to)
        if to.suffix not in (".csv", ".nc") or to.is_dir():
            raise UserError(f"--to must be a FILE ending in .csv or .nc, got {a.to!r}")
        if a.name not in data.SCHEMAS:
            raise UserError(f"data export: unknown dataset {a.name!r}; known: {', '.join(sorted(data.SCHEMAS))}")
        try:
            sel = json.loads(a.select) if a.select else {}
        except json.JSONDecodeError as err:
            raise UserError(f"--select is not JSON ({err.msg}): {a.select!r}") from None
        if not isinstance(sel, dict):
            raise UserError(f"--select must be a JSON object of selectors, got {a.select!r}")
        ds = data.load(a.name, **sel)
        tmp = to.with_name(f".{to.name}.tmp")
        try:
            if to.suffix == ".csv":  # a tidy table: one row per coordinate tuple of the (phibar, z) variables
                keep = [v for v in ds.data_vars if set(ds[v].dims) <= {"phibar", "z", "t", "r", "state"}
                        and ds[v].ndim == max(ds[w].ndim for w in ds.data_vars if "sample" not in ds[w].dims)]
                ds[keep].to_dataframe().reset_index().to_csv(tmp, index=False)
            else:
                ds.to_netcdf(tmp, engine="h5netcdf")
            tmp.replace(to)
        finally:
            tmp.unlink(missing_ok=True)
        print(to)
    return 0


def _out_file(text: str) -> Path:
    """--out: a FILE.nc whose directory exists (an existing file is replaced, atomically)."""
    out = Path(text)
    if out.is_dir():
        raise UserError(f"--out {text}: is a directory (give a FILE.nc)")
    if out.suffix != ".nc":
        raise UserError(f"--out must be a FILE ending in .nc, got {text!r}")
    if not out.parent.is_dir():
        raise UserError(f"--out {text}: directory {out.parent} does not exist")
    return out


def _input_file(text: str, what: str) -> Path:
    path = Path(text)
    if path.is_dir():
        raise UserError(f"{what} {text}: is a directory")
    if not path.is_file():
        raise UserError(f"{what} {text}: no such file")
    return path


def _read_frames(paths: list[str], steps_from: int | None) -> tuple[list, list[dict]]:
    """Every frame of every DUMP (in the order given), refusing empty files and repeated timesteps."""
    from . import dumps
    from .cbook import sha256

    frames, inputs, seen = [], [], {}
    for text in paths:
        path = _input_file(text, "DUMP")
        got = dumps.read(path)
        if not got:
            raise UserError(f"DUMP {text}: no frames (an empty file?)")
        for f in got:
            if f.timestep in seen:
                raise UserError(f"DUMP {text}: timestep {f.timestep} is also in {seen[f.timestep]} "
                                "(a frame given twice would be averaged twice)")
            seen[f.timestep] = text
        inputs.append({"file": text, "sha256": sha256(path), "frames": len(got)})
        frames += got
    if steps_from is not None:
        kept = [f for f in frames if f.timestep >= steps_from]
        if not kept:
            raise UserError(f"--steps-from {steps_from}: no frame at or after it (timesteps "
                            f"{min(seen)} to {max(seen)})")
        frames = kept
    return frames, inputs


def _species_count(frames: list, name: str, types: list[int]) -> str:
    """``small (types 1 3) 556``: the mean number of grains of these types per frame."""
    import numpy as np

    if not types:
        return f"{name} none"
    n = np.mean([np.isin(f["type"], types).sum() for f in frames])
    return f"{name} (type{'s' if len(types) > 1 else ''} {' '.join(map(str, types))}) {n:.6g}"


def _image_report(frames: list, base_types: tuple[int, ...], most: int = 20) -> tuple[dict, str | None]:
    """Contacts through two periodic images of one grain in up to ``most`` frames (evenly spaced), pairs of two
    base grains left out: the record for the dataset, and a warning line when there are any (:mod:`bidiseg.contacts`).
    A frame that cannot be checked (a tilted box, no periodic axis, a side not longer than a grain) is recorded as
    such; it never stops the coarse-graining."""
    import numpy as np

    from . import dumps

    picks = sorted({int(k) for k in np.linspace(0, len(frames) - 1, min(most, len(frames)))})
    got, skipped = [], []
    for k in picks:
        fr = frames[k]
        try:
            c = dumps.image_contacts(fr, frozen=np.isin(fr["type"], base_types) if "type" in fr else None)
        except ValueError as err:
            c, why = None, str(err)
        else:
            why = "a tilted box or no periodic axis"
        if c is None:
            skipped.append(why)
        else:
            got.append((fr.timestep, c))
    if not got:
        return {"checked_frames": 0, "note": f"not checked: {skipped[0]}"}, None
    contacts, double = sum(c.contacts for _, c in got), sum(c.n_double for _, c in got)
    rec = {"checked_frames": len(got), "contacts": contacts, "double_image": double,
           "timesteps": [t for t, _ in got], "not_checked_frames": len(skipped)}
    if not double:
        return rec, None
    return rec, (f"warning: {double} of {contacts} contacts in {len(got)} frame(s) touch two periodic images of one "
                 "grain (a periodic side is shorter than twice the largest contact distance): if these dumps come "
                 "from LAMMPS with a history contact law (e.g. tangential linear_history), both contacts carried "
                 "one history, so their tangential forces were wrong (bidiseg.contacts)")


def _cg(a: argparse.Namespace) -> int:
    import math

    from . import __version__, data, dumps

    out = _out_file(a.out)
    if a.c is not None and not (math.isfinite(a.c) and a.c > 0):
        raise UserError(f"--c must be a finite width > 0 (in d^s), got {a.c:g}")
    if not (math.isfinite(a.dz) and a.dz > 0):
        raise UserError(f"--dz must be a finite spacing > 0 (in d^s), got {a.dz:g}")
    frames, inputs = _read_frames(a.dumps, a.steps_from)
    try:
        small = dumps.check_types(frames, tuple(a.large_types), tuple(a.base_types))
    except dumps.TypeSelectionError as err:
        raise UserError(f"--{err.which}-types: {err}") from None
    if a.c is not None and a.dz >= a.c:
        raise UserError(f"--dz {a.dz:g} must be smaller than --c {a.c:g}")
    ds = dumps.coarse_grain(frames, tuple(a.large_types), tuple(a.base_types), a.c, a.dz)
    images, warning = _image_report(frames, tuple(a.base_types))
    ds.attrs.update(
        double_image_contacts=json.dumps(images),
        source="user", inputs=json.dumps(inputs), theta=a.theta, bidiseg_version=__version__,
        large_types=json.dumps(a.large_types), base_types=json.dumps(a.base_types),
        history="bidiseg cg " + " ".join(sys.argv[2:] if a.argv is None else a.argv[1:]),
        z_origin=(f"top of the base: {dumps.BASE_PERCENTILE}th percentile of z_i + d_i/2 over types "
                  f"{' '.join(map(str, a.base_types))}") if a.base_types else "bottom of the lowest grain, min(z_i - d_i/2)",
        title="Steady phi_s(z) coarse-grained from user LAMMPS dumps (Appendix B)",
        note=f"Lengths in units of the small grains' mean diameter d^s = {ds.attrs['d_s']:g} (dump units); "
             "u is not computed (NaN).")
    try:
        data.write_dataset(ds, "profiles", out)
    except OSError as err:
        raise UserError(f"--out {out}: cannot write ({err.strerror or err})") from None
    steps = json.loads(ds.attrs["timesteps"])
    at = ds.attrs
    print(f"{len(frames)} frames from {len(inputs)} file(s), timesteps {min(steps)} to {max(steps)}")
    print("grains per frame: " + ", ".join(_species_count(frames, name, types) for name, types in
                                          (("small", sorted(small)), ("large", a.large_types), ("base", a.base_types))))
    print(f"d^s = {at['d_s']:.4g}, d^l = {at['d_l']:.4g} (dump units): R = {at['R']:.4g}")
    print(f"c = {at['c']:.4g} d^s{' (0.8 d^l)' if a.c is None else ''}, dz = {a.dz:g} d^s; z = 0 at the {at['z_origin']}")
    print(f"h = {float(ds.h[0]):.4g} d^s; phibar = {float(ds.phibar[0]):.4f} (depth average 4.11; "
          f"small volume / total volume {at['phibar_volume']:.4f})")
    if warning:
        print(warning)
    print(f"wrote {out}")
    return 0


def _load_profiles(paths: list[str]):
    """The profiles of every FILE.nc on one z grid (one size ratio; c the largest of the files')."""
    import math

    import xarray as xr

    from . import data

    sets = [data.read_dataset(_input_file(p, "FILE"), "profiles") for p in paths]
    R0 = float(sets[0].attrs["R"])
    for p, ds in zip(paths[1:], sets[1:]):
        if abs(float(ds.attrs["R"]) - R0) > 0.05 * R0:
            raise UserError(f"FILE {p}: R = {float(ds.attrs['R']):.4g} differs from R = {R0:.4g} of {paths[0]} "
                            "(fit one size ratio at a time)")
    parts = [ds[["phi_s", "h"]] for ds in sets]
    ds = xr.concat(parts, dim="phibar", join="outer", combine_attrs="drop") if len(parts) > 1 else parts[0]
    cs = [float(s.attrs["c"]) for s in sets if math.isfinite(float(s.attrs.get("c", math.nan)))]
    ds.attrs = {"R": float(sum(float(s.attrs["R"]) for s in sets) / len(sets))} | ({"c": max(cs)} if cs else {})
    return ds


def _fit_json(res, ds, spacing: float, files: list[str]) -> str:
    import math

    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    return json.dumps({
        "flux": res.flux_kind, "params": {k: clean(v) for k, v in res.params.items()},
        "stderr": {k: clean(v) for k, v in res.stderr.items()}, "rms": clean(res.rms), "n_points": res.n,
        "success": res.success, "message": res.message, "D0": res.D0, "spacing": spacing,
        "phibar": [float(p) for p in ds.phibar.values], "R": ds.attrs["R"], "c": ds.attrs.get("c"), "files": files,
    }, indent=1)


def _fit(a: argparse.Namespace) -> int:
    import math

    from . import fitting

    if not (math.isfinite(a.D0) and a.D0 > 0):
        raise UserError(f"--D0 must be a finite diffusivity > 0, got {a.D0:g}")
    if a.spacing is not None and not (math.isfinite(a.spacing) and a.spacing > 0):
        raise UserError(f"--spacing must be a finite distance > 0 (in d^s), got {a.spacing:g}")
    ds = _load_profiles(a.files)
    try:
        spacing = fitting.default_spacing(ds) if a.spacing is None else a.spacing
    except ValueError as err:
        raise UserError(f"--spacing is needed: {err}") from None
    try:
        res = fitting.fit_profiles(ds, flux=a.flux, D0=a.D0, spacing=spacing)
    except RuntimeError as err:  # no admissible parameters, or a flat direction in the cost
        print(f"bidiseg fit: fit failed: {str(err).splitlines()[0]}", file=sys.stderr)
        return 1
    if a.json:
        print(_fit_json(res, ds, spacing, a.files))
    else:
        eq = {"cubic": "5.13", "quintic": "5.14"}[a.flux]
        pbs = ", ".join(f"{p:.4g}" for p in ds.phibar.values)
        print(f"{a.flux} flux ({eq}) fitted to {ds.sizes['phibar']} profile(s) (phibar {pbs}) at R = "
              f"{ds.attrs['R']:.4g}: {res.n} points spaced >= {spacing:g} d^s, D0 = {a.D0:g}")
        if res.success:
            for k, v in res.params.items():
                print(f"  {k:6s} = {v:.4g} +- {res.stderr[k]:.2g}")
            print(f"rms {res.rms:.3g}")
    if not res.success:
        print(f"bidiseg fit: fit failed: {res.message}", file=sys.stderr)
        return 1
    return 0


LAUNCHER_HELP = ("command prefix that starts the LAMMPS worker instead of `mpiexec -n R`, with {ranks} and "
                 "optionally {threads} filled in, e.g. 'srun -n {ranks} -c {threads}' (split like a shell line, "
                 "run without a shell; default: $BIDISEG_LAUNCHER, else mpiexec)")


def _add_build_options(b: argparse.ArgumentParser) -> None:
    """The options of ``build`` beyond those it shares with ``plan``: resources and job emission."""
    b.add_argument("--ranks", type=_positive, default=1, help="MPI ranks per scene (>= 1, default: 1)")
    b.add_argument("--threads", type=_positive, default=1, help="OpenMP threads per rank (>= 1, default: 1)")
    b.add_argument("--launcher", default=None, metavar="TEMPLATE", help=LAUNCHER_HELP)
    b.add_argument("--emit-jobs", default=None, metavar="DIR",
                   help="run nothing: write one batch script per missing scene, an archive step that depends on "
                        "them and submit.sh into DIR (refused if DIR is not empty, unless --force)")
    b.add_argument("--scheduler", default=None, choices=["slurm", "pbs", "sh"],
                   help="with --emit-jobs: batch system of the scripts (default: slurm; sh runs them in turn)")
    b.add_argument("--force", action="store_true", help="with --emit-jobs: write into a non-empty DIR")


def main(argv: list[str] | None = None) -> int:
    """The ``bidiseg`` command.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 success, 1 a failed check or fit, 2 a mistake in the command line or the data.
    """
    from . import __version__

    ap = argparse.ArgumentParser(prog="bidiseg", description="Replication package for Gamble, Webb, Gray & Johnson "
                                 "(JFM 2026): steady and transient segregation models, fits, coarse-graining, DEM scenes.")
    ap.add_argument("--version", action="version", version=f"bidiseg {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("regenerate", help="run a DEM scene with LAMMPS (resumes an interrupted run)")
    r.add_argument("scene")
    r.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
    r.add_argument("--ranks", type=_positive, default=1, help="MPI ranks (>= 1)")
    r.add_argument("--threads", type=_positive, default=1, help="OpenMP threads per rank (>= 1)")
    r.add_argument("--root", default="runs", help="directory holding the run directories (default: runs)")
    r.add_argument("--max-seconds", type=float, default=None, help="stop after this wall time (resume later)")
    r.add_argument("--products", action="store_true", help="coarse-grain the finished run into data/ datasets")
    r.add_argument("--launcher", default=None, metavar="TEMPLATE", help=LAUNCHER_HELP)
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_regenerate)
    s = sub.add_parser("scenes", help="list the scene catalogue of a tier")
    s.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
    s.set_defaults(func=_scenes)
    graph_parsers = {}
    for name, fn, hlp in (("plan", _plan, "what a figure needs, what exists, what it would cost"),
                          ("build", _build, "run exactly the missing pieces for these figures")):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("figs", nargs="+", help="book pages, e.g. fig02 fig15")
        p.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
        p.add_argument("--runs", default="runs", help="directory holding the run directories (default: runs)")
        p.set_defaults(func=fn)
        graph_parsers[name] = p
    _add_build_options(graph_parsers["build"])
    ck = sub.add_parser("checkpoint", help="pack unfinished runs (and finished starts that may be sampled on) into "
                                            "data/inflight (save) or unpack them (restore)")
    ck.add_argument("action", choices=["save", "restore"])
    ck.add_argument("--runs", default="runs", help="directory holding the run directories (default: runs)")
    ck.add_argument("--to", default=None, help="checkpoint directory (default: data/inflight of the archive)")
    ck.set_defaults(func=_checkpoint)
    stp = sub.add_parser("status", help="where each run under --runs stands (stage, time, samples, wall, flow)")
    stp.add_argument("--runs", default="runs", help="directory holding the run directories (default: runs)")
    stp.add_argument("--inflight", action="store_true",
                     help="the checkpoints committed in data/inflight instead of the runs under --runs")
    stp.add_argument("--json", action="store_true", help="a JSON list, one object per run")
    stp.add_argument("--markdown", action="store_true", help="a Markdown table of the unfinished runs")
    stp.set_defaults(func=_status)
    ar = sub.add_parser("archive", help="store every finished profile series into data/ (with provenance)")
    ar.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
    ar.add_argument("--runs", default="runs", help="directory holding the run directories (default: runs)")
    ar.set_defaults(func=_archive)
    ce = sub.add_parser("certify", help="each archived two-sided phibar's steady certificate, and the min_samples "
                                        "to declare if its pair is to be sampled on")
    ce.add_argument("--tier", default="deep", choices=TIER_NAMES, help="fidelity tier (default: deep)")
    ce.set_defaults(func=_certify)
    cl = sub.add_parser("claims", help="the claims ledger: a verdict on each claim of the paper from one tier's data")
    cl.add_argument("--tier", default="mini", choices=TIER_NAMES, help="whose data to judge (default: mini, the shipped archive)")
    cl.add_argument("--json", action="store_true", help="a JSON list of verdicts (id, figure, claim, status, ...)")
    cl.set_defaults(func=_claims)
    d = sub.add_parser("data", help="the data archive: list, fetch NAME, verify, export NAME --to FILE")
    d.add_argument("action", choices=["list", "fetch", "verify", "export"],
                   help="list the archive; fetch a Zenodo file; verify every hash; export a dataset")
    d.add_argument("name", nargs="?", help="fetch: a file of the Zenodo record (e.g. phi_s_R6_theta25.csv); "
                   "export: a dataset (profiles, rdf, snapshots, spacetime, cgscan, field2d)")
    d.add_argument("--to", metavar="FILE", help="export: FILE.csv (a tidy table) or FILE.nc (netCDF), by suffix")
    d.add_argument("--select", help='selectors as JSON, e.g. \'{"R": 6, "theta": 25, "tier": "mini"}\'')
    d.set_defaults(func=_data)
    cg = sub.add_parser("cg", help="coarse-grain your own LAMMPS dumps into a steady profile (Appendix B)",
                        description="Time-average the frames of LAMMPS text dumps (dump custom: type, diameter or "
                                    "radius, x y z / xu yu zu / xs ys zs; plain or .gz) into phi_s(z), Phi(z) and h "
                                    "in the profiles schema. Lengths are in the small grains' mean diameter d^s.")
    cg.add_argument("dumps", nargs="+", metavar="DUMP", help="LAMMPS text dump(s), one or many frames each")
    cg.add_argument("--out", required=True, metavar="FILE.nc", help="netCDF file to write (replaced atomically)")
    cg.add_argument("--c", type=float, default=None, metavar="WIDTH",
                    help="coarse-graining width in d^s (default 0.8 d^l, Appendix B; the Gaussian is cut at 3c)")
    cg.add_argument("--large-types", type=int, nargs="+", default=[2], metavar="T",
                    help="grain types of the large species (default: 2); every other non-base type is small")
    cg.add_argument("--base-types", type=int, nargs="+", default=[], metavar="T",
                    help="grain types of a frozen base: excluded, and z = 0 is its top (95th percentile of "
                         "z_i + d_i/2); without it z = 0 is the bottom of the lowest grain")
    cg.add_argument("--dz", type=float, default=0.1, help="profile grid spacing in d^s (default: 0.1)")
    cg.add_argument("--theta", type=float, default=float("nan"), metavar="DEG",
                    help="slope angle in degrees, stored as metadata only (default: unknown, NaN)")
    cg.add_argument("--steps-from", type=int, default=None, metavar="STEP",
                    help="use only frames at or after this timestep (e.g. once the flow is steady)")
    cg.set_defaults(func=_cg)
    ft = sub.add_parser("fit", help="fit the cubic (5.13) or quintic (5.14) flux to steady profiles (§6)",
                        description="Least-squares fit of the steady model (5.15) to every profile of the files at "
                                    "once (one size ratio), as §6 does; prints parameters, standard errors and RMS. "
                                    "Exit status 1: the data cannot determine the flux (flat profiles, phi_s "
                                    "outside [0, 1], parameters not identifiable); 2: a bad command line.")
    ft.add_argument("files", nargs="+", metavar="FILE.nc", help="profiles datasets (from bidiseg cg or the archive)")
    ft.add_argument("--flux", required=True, choices=["cubic", "quintic"], help="flux function: cubic (A, phi_n) "
                    "or quintic (B1..B4)")
    ft.add_argument("--D0", type=float, default=paper.D0,
                    help=f"dimensionless diffusivity D0 (default: {paper.D0:g}, §5)")
    ft.add_argument("--spacing", type=float, default=None, metavar="S",
                    help="fit-point spacing in d^s (default: the paper's rule, the smallest whole number of d^s "
                         "above the coarse-graining width c stored in the files: 3 at R = 3, 5 at R = 6)")
    ft.add_argument("--json", action="store_true", help='print {"params", "stderr", "rms", ...} as JSON')
    ft.set_defaults(func=_fit)
    a = ap.parse_args(argv)
    a.argv = argv
    try:
        return a.func(a)
    except BrokenPipeError:  # `bidiseg scenes | head`: the reader left; nothing to report (Python docs' recipe)
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (UserError, CheckpointError, KeyError, LookupError, ValueError, ConnectionError) as err:
        msg = err.args[0] if isinstance(err, KeyError) and err.args else str(err)
        print(f"bidiseg {a.cmd}: error: {str(msg).splitlines()[0] if msg else type(err).__name__}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
