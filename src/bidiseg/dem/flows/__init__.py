"""The kinds of DEM flow, one module each; importing this package registers every one of them with
:class:`bidiseg.dem.flow.Flow` (a new kind of flow is a new module here, found by name)."""

from __future__ import annotations

import importlib
import pkgutil

from .inclined_plane import InclinedPlane
from .simple_shear import SimpleShear

for _mod in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_mod.name}")

__all__ = ["InclinedPlane", "SimpleShear"]
