"""Sphinx extension for the API page (book/api.md): napoleon reads NumPy sections of functions and classes only.

Napoleon parses the docstring of a constant or property as ``type: description`` (Google style), so a doc comment
such as ``#: Table 1: fitted parameters`` would render "Table 1" as a type and, with ``-n``, warn about it.  Before
napoleon runs, the docstrings of data, attributes and properties are set aside; after it, they are put back.
"""

from __future__ import annotations

_PLAIN = ("data", "attribute", "property")
_KEPT: dict[str, list[str]] = {}


def _set_aside(app, what, name, obj, options, lines):
    if what in _PLAIN:
        _KEPT[name] = list(lines)
        lines[:] = []


def _put_back(app, what, name, obj, options, lines):
    if what in _PLAIN and name in _KEPT:
        lines[:] = _KEPT.pop(name)


def setup(app):
    app.setup_extension("sphinx.ext.napoleon")  # napoleon's handler has the default priority, 500
    app.connect("autodoc-process-docstring", _set_aside, priority=100)
    app.connect("autodoc-process-docstring", _put_back, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
