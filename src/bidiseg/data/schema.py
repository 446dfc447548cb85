"""The archive's dataset schemas (documented in data/README.md), validated on every load and write.

Units are in the paper's scales: lengths in d^s, times in (d^s/g)^(1/2) (chute) or 1/gammadot (shear),
velocities in (g d^s)^(1/2).
"""

from __future__ import annotations

import xarray as xr

__all__ = ["SCHEMAS", "SchemaError", "validate", "annotate", "SOURCES", "PROVENANCE_COMMON", "PROVENANCE_REGENERATED",
           "PROVENANCE_USER"]

LENGTH, TIME, VELOCITY, ONE = "d^s", "(d^s/g)^(1/2)", "(g d^s)^(1/2)", "1"

#: name -> {"vars": {var: (dims, units, long_name)}, "coords": {coord: (units, long_name)}, "attrs": [...]}
#: (its value is long: read it in the source, or print it)
#:
#: :meta hide-value:
SCHEMAS: dict[str, dict] = {
    "profiles": {
        "vars": {
            "phi_s": (("phibar", "z"), ONE, "small-particle concentration phi^s (B2), time-averaged"),
            "Phi": (("phibar", "z"), ONE, "total solids volume fraction Phi = Phi^s + Phi^l (B1)"),
            "u": (("phibar", "z"), VELOCITY, "down-slope velocity u (B5), time-averaged"),
            "h": (("phibar",), LENGTH, "free-surface height: time-averaged Phi falls below 0.1 (Appendix B)"),
        },
        "coords": {"phibar": (ONE, "bulk small-particle fraction phibar^s"), "z": (LENGTH, "slope-normal height above the base")},
        "attrs": ["R", "theta", "c", "base_offset"],
        # what the steady-state gate (bidiseg.steadiness) and the flow checks need; written by the profiles producer
        # from version 2 on (the series archived before it keep time averages only)
        "optional": {
            "phi_s_samples": (("phibar", "sample", "z"), ONE, "phi^s of each sampled snapshot, before time-averaging"),
            "z_com": (("phibar", "sample"), LENGTH, "centre of mass of the large grains in each sample, above the base"),
            "u_mean": (("phibar", "sample"), VELOCITY, "mass-weighted mean down-slope velocity in each sample (v5 on)"),
            "t_sample": (("phibar", "sample"), TIME, "time of each sample since the flow started"),
            "bulk_Phi": (("phibar",), ONE, "bulk solids fraction: median Phi over h/4 < z < 3h/4"),
            "slip": (("phibar",), ONE, "base slip u(0) / u(0.95 h), u(0) of the grains at the base top (v4 on)"),
            "slip_cg": (("phibar",), ONE, "u(0) / u(0.95 h) of the coarse-grained profile (broad c: an upper bound)"),
            "n_large": (("phibar",), ONE, "number of large grains in the flow"),
            # version 3: the flow stage's record, per worker chunk (NaN-padded between runs)
            "t_history": (("phibar", "step"), TIME, "time since the flow started, per chunk of the flow stage"),
            "u_history": (("phibar", "step"), VELOCITY, "mass-weighted mean down-slope velocity of the flowing grains"),
            "z_com_history": (("phibar", "step"), LENGTH, "centre of mass of the large grains, above the base"),
            # a tier run from both starts of §2.1 (products.two_sided_series): each start's values; the variables
            # above then hold the mean over the starts, and the per-sample ones gain initial_condition after phibar
            "phi_s_ic": (("phibar", "initial_condition", "z"), ONE, "time-averaged phi^s of each start"),
            "h_ic": (("phibar", "initial_condition"), LENGTH, "free-surface height of each start"),
            "bulk_Phi_ic": (("phibar", "initial_condition"), ONE, "bulk solids fraction of each start"),
            "slip_ic": (("phibar", "initial_condition"), ONE, "base slip u(0) / u(0.95 h) of each start"),
            "slip_cg_ic": (("phibar", "initial_condition"), ONE, "coarse-grained u(0) / u(0.95 h) of each start"),
            "n_large_ic": (("phibar", "initial_condition"), ONE, "number of large grains of each start"),
        },
    },
    # one run of the deep tier's contact-time test (catalogue.tc_pair): dem.products.chute_profile with provenance
    "tcrun": {
        "vars": {
            "phi_s": (("z",), ONE, "small-particle concentration phi^s (B2), time-averaged over the samples"),
            "Phi": (("z",), ONE, "total solids volume fraction Phi = Phi^s + Phi^l (B1)"),
            "u": (("z",), VELOCITY, "down-slope velocity u (B5), time-averaged"),
            "phi_s_samples": (("sample", "z"), ONE, "phi^s of each sampled snapshot"),
            "z_com": (("sample",), LENGTH, "centre of mass of the large grains in each sample, above the base"),
            "t_sample": (("sample",), TIME, "time of each sample since the flow started"),
            "t_history": (("step",), TIME, "time since the flow started, per chunk of the flow stage"),
            "u_history": (("step",), VELOCITY, "mass-weighted mean down-slope velocity of the flowing grains"),
            "z_com_history": (("step",), LENGTH, "centre of mass of the large grains, above the base"),
        },
        "coords": {"z": (LENGTH, "slope-normal height above the base")},
        "attrs": ["R", "theta", "phibar", "t_c", "c"],
    },
    "spacetime": {
        "vars": {
            "phi_s": (("t", "z"), ONE, "small-particle concentration phi^s(t, z) at fine coarse-graining"),
            "u": (("t", "z"), VELOCITY, "down-slope velocity u(t, z)"),
        },
        "coords": {"t": (TIME, "time"), "z": (LENGTH, "slope-normal / velocity-gradient coordinate")},
        "attrs": ["R", "c"],
    },
    "rdf": {
        "vars": {"g": (("state", "r"), ONE, "large-pair radial distribution function g(r) (3.1)")},
        "coords": {"r": (LENGTH, "pair separation r"), "state": ("", "which state (e.g. strain window)")},
        "attrs": ["R", "dr", "n_snapshots", "window"],
    },
    "field2d": {
        "vars": {"phi_s": (("y", "z"), ONE, "small-particle concentration phi^s(y, z) (B3, B4)")},
        "coords": {"y": (LENGTH, "cross-flow / vorticity coordinate"), "z": (LENGTH, "velocity-gradient coordinate")},
        "attrs": ["R", "c"],
    },
    "snapshots": {
        "vars": {
            "x": (("frame", "particle"), LENGTH, "down-slope / flow position x"),
            "y": (("frame", "particle"), LENGTH, "cross-slope / vorticity position y"),
            "z": (("frame", "particle"), LENGTH, "slope-normal height above the top of the base"),
            "d": (("frame", "particle"), LENGTH, "diameter"),
            "species": (("frame", "particle"), ONE, "0 = small, 1 = large"),
        },
        "coords": {"t": (TIME, "time since the flow started")},
        "attrs": ["R", "Lx", "Ly"],
    },
    "cgscan": {
        "vars": {
            "phi_s": (("phibar", "c"), ONE, "phi^s at z = z_probe against the coarse-graining width c (B1, B2)"),
            "z_probe": (("phibar",), LENGTH, "height where phi^s(c) is taken (mid-depth, h/2)"),
            "phi_s_fine": (("phibar", "z"), ONE, "phi^s(z) coarse-grained at c = c_fine, time-averaged"),
        },
        "coords": {"phibar": (ONE, "bulk small-particle fraction phibar^s"), "c": (LENGTH, "coarse-graining width"),
                   "z": (LENGTH, "slope-normal height above the base")},
        "attrs": ["R", "theta", "c_fine"],
    },
}

#: attributes every dataset carries
PROVENANCE_COMMON = ["source", "bidiseg_version"]
#: attributes of regenerated (DEM) data
PROVENANCE_REGENERATED = ["scene", "tier", "lammps_version", "deck_hash", "seeds", "ranks", "threads"]
#: data coarse-grained from a user's own dumps (``bidiseg cg``): the input files and their SHA-256s, as JSON
PROVENANCE_USER = ["inputs"]
#: the values of the ``source`` attribute
SOURCES = ("zenodo", "regenerated", "user")


class SchemaError(ValueError):
    """A dataset does not match its schema; the message names the variable."""


def _allowed_dims(ds: xr.Dataset, dims: tuple[str, ...]) -> list[tuple[str, ...]]:
    """A series run from both starts (an ``initial_condition`` dimension) keeps its per-sample and history
    variables per start: ``initial_condition`` right after ``phibar``."""
    dims = tuple(dims)
    if "initial_condition" in ds.dims and dims[:1] == ("phibar",) and "initial_condition" not in dims:
        return [dims, dims[:1] + ("initial_condition",) + dims[1:]]
    return [dims]


def validate(ds: xr.Dataset, name: str) -> xr.Dataset:
    """Check a dataset against its schema: variables, dims, units, coordinates, attributes and provenance.

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset.
    name : str
        Its schema in :data:`SCHEMAS`.

    Returns
    -------
    xarray.Dataset
        ``ds`` itself.

    Raises
    ------
    SchemaError
        Naming the first variable, coordinate or attribute that does not match.
    """
    if name not in SCHEMAS:
        raise SchemaError(f"unknown dataset {name!r}; known: {sorted(SCHEMAS)}")
    sch = SCHEMAS[name]
    for var, (dims, units, _) in sch["vars"].items():
        if var not in ds.variables:
            raise SchemaError(f"{name}: missing variable {var!r}")
        if tuple(ds[var].dims) != tuple(dims):
            raise SchemaError(f"{name}: variable {var!r} has dims {ds[var].dims}, expected {dims}")
        if ds[var].attrs.get("units") != units:
            raise SchemaError(f"{name}: variable {var!r} has units {ds[var].attrs.get('units')!r}, expected {units!r}")
    for var, (dims, units, _) in sch.get("optional", {}).items():
        if var in ds.variables and (tuple(ds[var].dims) not in _allowed_dims(ds, dims)
                                    or ds[var].attrs.get("units") != units):
            raise SchemaError(f"{name}: optional variable {var!r} must have dims {dims} and units {units!r}, got "
                              f"{ds[var].dims} and {ds[var].attrs.get('units')!r}")
    for coord, (units, _) in sch["coords"].items():
        if coord not in ds.coords:
            raise SchemaError(f"{name}: missing coordinate {coord!r}")
        if units and ds[coord].attrs.get("units") != units:
            raise SchemaError(f"{name}: coordinate {coord!r} has units {ds[coord].attrs.get('units')!r}, expected {units!r}")
    for a in sch["attrs"] + PROVENANCE_COMMON:
        if a not in ds.attrs:
            raise SchemaError(f"{name}: missing attribute {a!r}")
    if ds.attrs["source"] not in SOURCES:
        raise SchemaError(f"{name}: attribute 'source' must be one of {', '.join(SOURCES)}, got {ds.attrs['source']!r}")
    required = {"regenerated": PROVENANCE_REGENERATED, "user": PROVENANCE_USER}.get(ds.attrs["source"], [])
    for a in required:
        if a not in ds.attrs:
            raise SchemaError(f"{name}: {ds.attrs['source']} data must carry provenance attribute {a!r}")
    return ds


def annotate(ds: xr.Dataset, name: str) -> xr.Dataset:
    """Put the schema's units and long names on every variable and coordinate (CF style).

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset, changed in place.
    name : str
        Its schema in :data:`SCHEMAS`.

    Returns
    -------
    xarray.Dataset
        ``ds``, with ``attrs["dataset"] = name``.
    """
    sch = SCHEMAS[name]
    for var, (_, units, long_name) in (sch["vars"] | sch.get("optional", {})).items():
        if var in ds.variables:
            ds[var].attrs.update(units=units, long_name=long_name)
    for coord, (units, long_name) in sch["coords"].items():
        if coord in ds.coords:
            ds[coord].attrs.update(units=units, long_name=long_name)
    ds.attrs["dataset"] = name
    ds.attrs.setdefault("Conventions", "CF-1.8")
    return ds
