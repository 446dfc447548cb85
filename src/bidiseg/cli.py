"""Command line: ``bidiseg regenerate SCENE --tier T``, ``bidiseg scenes``, ``bidiseg data ...``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bidiseg")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("regenerate", help="run a DEM scene with LAMMPS (resumes an interrupted run)")
    r.add_argument("scene")
    r.add_argument("--tier", default="laptop")
    r.add_argument("--ranks", type=int, default=1)
    r.add_argument("--threads", type=int, default=1)
    r.add_argument("--root", default="runs")
    r.add_argument("--max-seconds", type=float, default=None)
    r.add_argument("--products", action="store_true", help="coarse-grain the finished run into data/ datasets")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(func=_regenerate)
    s = sub.add_parser("scenes", help="list the scene catalogue of a tier")
    s.add_argument("--tier", default="laptop")
    s.set_defaults(func=_scenes)
    a = ap.parse_args(argv)
    return a.func(a)


if __name__ == "__main__":
    sys.exit(main())
