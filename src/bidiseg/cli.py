"""Command line: ``bidiseg regenerate SCENE --tier T``, ``bidiseg scenes``, ``bidiseg data ...``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .dem.checkpoint import CheckpointError  # stdlib only: keeps `--help` light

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
                   max_seconds=a.max_seconds)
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

    for line in graph.build(a.figs, a.tier, runs=Path(a.runs)):
        print(line)
    return 0


def _archive(a: argparse.Namespace) -> int:
    from . import graph

    for line in graph.archive_finished(a.tier, Path(a.runs)):
        print(line)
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
        sel = json.loads(a.select) if a.select else {}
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bidiseg")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("regenerate", help="run a DEM scene with LAMMPS (resumes an interrupted run)")
    r.add_argument("scene")
    r.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
    r.add_argument("--ranks", type=_positive, default=1, help="MPI ranks (>= 1)")
    r.add_argument("--threads", type=_positive, default=1, help="OpenMP threads per rank (>= 1)")
    r.add_argument("--root", default="runs", help="directory holding the run directories (default: runs)")
    r.add_argument("--max-seconds", type=float, default=None, help="stop after this wall time (resume later)")
    r.add_argument("--products", action="store_true", help="coarse-grain the finished run into data/ datasets")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(func=_regenerate)
    s = sub.add_parser("scenes", help="list the scene catalogue of a tier")
    s.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
    s.set_defaults(func=_scenes)
    for name, fn, hlp in (("plan", _plan, "what a figure needs, what exists, what it would cost"),
                          ("build", _build, "run exactly the missing pieces for these figures")):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("figs", nargs="+", help="book pages, e.g. fig02 fig15")
        p.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
        p.add_argument("--runs", default="runs", help="directory holding the run directories (default: runs)")
        p.set_defaults(func=fn)
    ck = sub.add_parser("checkpoint", help="pack unfinished runs into data/inflight (save) or unpack them (restore)")
    ck.add_argument("action", choices=["save", "restore"])
    ck.add_argument("--runs", default="runs", help="directory holding the run directories (default: runs)")
    ck.add_argument("--to", default=None, help="checkpoint directory (default: data/inflight of the archive)")
    ck.set_defaults(func=_checkpoint)
    ar = sub.add_parser("archive", help="store every finished profile series into data/ (with provenance)")
    ar.add_argument("--tier", default="mini", choices=TIER_NAMES, help="fidelity tier (default: mini)")
    ar.add_argument("--runs", default="runs", help="directory holding the run directories (default: runs)")
    ar.set_defaults(func=_archive)
    cl = sub.add_parser("claims", help="the claims ledger: a verdict on each claim of the paper from one tier's data")
    cl.add_argument("--tier", default="mini", choices=TIER_NAMES, help="whose data to judge (default: mini, the shipped archive)")
    cl.add_argument("--json", action="store_true", help="a JSON list of verdicts (id, figure, claim, status, ...)")
    cl.set_defaults(func=_claims)
    d = sub.add_parser("data", help="the data archive: list, fetch NAME, verify, export NAME --to FILE")
    d.add_argument("action", choices=["list", "fetch", "verify", "export"])
    d.add_argument("name", nargs="?")
    d.add_argument("--to")
    d.add_argument("--select", help='selectors as JSON, e.g. \'{"R": 6, "theta": 25, "tier": "mini"}\'')
    d.set_defaults(func=_data)
    a = ap.parse_args(argv)
    try:
        return a.func(a)
    except (UserError, CheckpointError, KeyError, LookupError, ValueError, ConnectionError) as err:
        msg = err.args[0] if isinstance(err, KeyError) and err.args else str(err)
        print(f"bidiseg {a.cmd}: error: {str(msg).splitlines()[0] if msg else type(err).__name__}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
