"""The public API is documented: ``__all__`` is right and every public function has a NumPy-style docstring.

For each module of :data:`MODULES`: every name in ``__all__`` exists, every public function and class defined in the
module is in ``__all__`` (the list drifted before), each has a docstring, public methods and properties have one, a
function (or a class with its own ``__init__``) taking parameters has a ``Parameters`` section, and a function
returning something has a ``Returns`` (or ``Yields``) section.  These docstrings are what ``book/api.md`` renders.
Add a module to :data:`MODULES` once its docstrings are written.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re

import pytest

MODULES = [
    "bidiseg.model",
    "bidiseg.steady",
    "bidiseg.shooting",
    "bidiseg.reference",
    "bidiseg.transient",
    "bidiseg.fitting",
    "bidiseg.coarse",
    "bidiseg.layers",
    "bidiseg.rdf",
    "bidiseg.phase",
    "bidiseg.steadiness",
    "bidiseg.cbook",
    "bidiseg.jobs",
    "bidiseg.cli",
    "bidiseg.data",
    "bidiseg.data.schema",
    "bidiseg.data.store",
    "bidiseg.data.zenodo",
    "bidiseg.dem.products",
    "bidiseg.dem.catalogue",
    "bidiseg.dem.layout",
    "bidiseg.graph",
    "bidiseg.runid",
    "bidiseg.dem.checkpoint",
    "bidiseg.dumps",
    "bidiseg.claims",
    "bidiseg.report",
    "bidiseg.modelcheck",
    "bidiseg.dem.run",
    "bidiseg.dem.worker",
    "bidiseg.dem.engine",
    "bidiseg.dem.deck",
    "bidiseg.dem.place",
    "bidiseg.dem.checks",
    "bidiseg.dem.flow",
    "bidiseg.dem.species",
    "bidiseg.dem.scene",
    "bidiseg.dem.flows.inclined_plane",
    "bidiseg.dem.flows.simple_shear",
]


def _section(doc: str, *names: str) -> bool:
    """Whether ``doc`` has a NumPy section headed by one of ``names`` (the name, then a dashed line)."""
    return any(re.search(rf"^\s*{n}\s*\n\s*-{{3,}}\s*$", doc, flags=re.MULTILINE) for n in names)


def _defined_here(module, obj) -> bool:
    return (inspect.isfunction(obj) or inspect.isclass(obj)) and getattr(obj, "__module__", None) == module.__name__


def _public(module) -> dict[str, object]:
    """The public functions and classes defined in ``module`` (not imported into it)."""
    return {n: o for n, o in vars(module).items() if not n.startswith("_") and _defined_here(module, o)}


def _parameters(func) -> list[str]:
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return []
    return [p for p in sig.parameters if p not in ("self", "cls")]


def _returns_something(func) -> bool:
    ann = inspect.signature(func).return_annotation
    return ann is not inspect.Signature.empty and ann not in (None, "None")


def _function_problems(name: str, func) -> list[str]:
    doc = inspect.getdoc(func) or ""
    if not doc.strip():
        return [f"{name}: no docstring"]
    out = []
    if _parameters(func) and not _section(doc, "Parameters"):
        out.append(f"{name}({', '.join(_parameters(func))}): no Parameters section")
    if _returns_something(func) and not _section(doc, "Returns", "Yields"):
        out.append(f"{name}: returns a value but has no Returns section")
    return out


def _class_problems(name: str, cls) -> list[str]:
    doc = inspect.getdoc(cls) or ""
    if not doc.strip() or (dataclasses.is_dataclass(cls) and doc.startswith(f"{cls.__name__}(")):
        return [f"{name}: no docstring"]  # a dataclass without one gets its signature as docstring
    out = []
    own_init = "__init__" in vars(cls) and not dataclasses.is_dataclass(cls)
    if own_init and _parameters(cls.__init__) and not _section(doc, "Parameters"):
        out.append(f"{name}({', '.join(_parameters(cls.__init__))}): no Parameters section")
    for attr, member in vars(cls).items():
        if attr.startswith("_"):
            continue
        target = member.fget if isinstance(member, property) else member
        if (inspect.isfunction(target) or isinstance(member, property)) and not inspect.getdoc(target):
            out.append(f"{name}.{attr}: no docstring")
    return out


@pytest.mark.parametrize("modname", MODULES)
def test_all_is_right(modname):
    module = importlib.import_module(modname)
    assert hasattr(module, "__all__"), f"{modname} has no __all__"
    absent = [n for n in module.__all__ if not hasattr(module, n)]
    assert not absent, f"{modname}.__all__ names what the module lacks: {absent}"
    assert len(set(module.__all__)) == len(module.__all__), f"{modname}.__all__ repeats a name"
    unlisted = sorted(set(_public(module)) - set(module.__all__))
    assert not unlisted, f"{modname}: public but not in __all__ (list them, or make them private): {unlisted}"


@pytest.mark.parametrize("modname", MODULES)
def test_public_api_has_numpy_docstrings(modname):
    module = importlib.import_module(modname)
    assert (module.__doc__ or "").strip(), f"{modname} has no module docstring"
    problems = []
    for name in module.__all__:
        obj = getattr(module, name)
        if inspect.isclass(obj):
            problems += _class_problems(f"{modname}.{name}", obj)
        elif inspect.isfunction(obj):
            problems += _function_problems(f"{modname}.{name}", obj)
    assert not problems, "\n".join(problems)


def test_the_check_catches_an_undocumented_function():
    def documented(x):
        """Twice x.

        Parameters
        ----------
        x : float
            A number.

        Returns
        -------
        float
            ``2 x``.
        """
        return 2 * x

    def bare(x) -> float:
        """Twice x."""
        return 2 * x

    assert _function_problems("documented", documented) == []
    assert _function_problems("bare", bare) == ["bare(x): no Parameters section",
                                                "bare: returns a value but has no Returns section"]
    assert _function_problems("none", lambda: None) == ["none: no docstring"]


def _docstrings(module):
    """(qualified name, docstring) of every public function, class, method and property defined in ``module``."""
    for name, obj in _public(module).items():
        yield name, inspect.getdoc(obj) or ""
        if inspect.isclass(obj):
            for mname, m in vars(obj).items():
                if not mname.startswith("_") and (inspect.isfunction(m) or isinstance(m, property)):
                    yield f"{name}.{mname}", inspect.getdoc(m) or ""


def _substitution_errors(doc: str) -> list[str]:
    """The 'undefined substitution' errors docutils reports for ``doc`` (``|text|`` is an RST substitution: the
    API page's -W build fails on it)."""
    import io

    from docutils.core import publish_doctree

    stream = io.StringIO()
    publish_doctree(doc, settings_overrides={"report_level": 3, "halt_level": 5, "warning_stream": stream})
    return [ln for ln in stream.getvalue().splitlines() if "Undefined substitution" in ln]


@pytest.mark.parametrize("modname", MODULES)
def test_docstrings_hold_no_rst_substitutions(modname):
    """|x| in a docstring is an RST substitution reference, an error in the API page's build (three slipped in)."""
    mod = importlib.import_module(modname)
    bad = {name: errs for name, doc in _docstrings(mod) if (errs := _substitution_errors(doc))}
    assert not bad, f"{modname}: write 'the absolute value of x', not |x|: {bad}"


def test_the_substitution_check_catches_one():
    assert _substitution_errors("The change is (|delta bulk Phi|) large.")
    assert not _substitution_errors("The change is (abs(delta bulk Phi)) large; a | b is fine.")


_XREF = re.compile(r":(?:func|data|class|meth|attr|mod|obj):`~?([^`<]+?)`")


def _private_targets(doc: str) -> list[str]:
    """The cross-reference targets in ``doc`` whose last part is private (``_name``): the API page renders no
    private object, so its nitpicky build (``-n -W``) fails on each such reference."""
    return [t for t in _XREF.findall(doc) if t.strip().rsplit(".", 1)[-1].startswith("_")]


@pytest.mark.parametrize("modname", MODULES)
def test_docstrings_reference_no_private_names(modname):
    """A public docstring's :func:`_x` is a dangling reference in the book build (CI failed on one after 25 min):
    name a private helper in literal quotes (````_x````), or not at all."""
    mod = importlib.import_module(modname)
    docs = [("module", mod.__doc__ or ""), *_docstrings(mod), *_data_comments(mod)]
    bad = {name: t for name, doc in docs if (t := _private_targets(doc))}
    assert not bad, f"{modname}: references to private names, which the API page does not render: {bad}"


def _data_comments(module):
    """(name, text) of the ``#:`` doc-comment of each public module-level name, which the API page renders too."""
    from sphinx.pycode import ModuleAnalyzer

    for (cls, name), lines in ModuleAnalyzer.for_module(module.__name__).find_attr_docs().items():
        if not cls and not name.startswith("_"):
            yield name, "\n".join(lines)


def test_the_private_reference_check_catches_one():
    assert _private_targets("unless it samples on (:func:`_samples_on`).") == ["_samples_on"]
    assert _private_targets("see :func:`bidiseg.graph._samples_on` and :data:`~x._Y`") == [
        "bidiseg.graph._samples_on", "x._Y"]
    assert _private_targets("see :func:`simulated_time`, :data:`THROUGHPUT` and ``_samples_on``") == []
    from bidiseg.dem import deck

    assert "NEIGHBOR_SKIN" in dict(_data_comments(deck))  # the #: comments are read
