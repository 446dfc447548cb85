"""nox sessions: `nox -s tests`, `nox -s build-book`, `nox -s book-check`, `nox -s lint`, `nox -s benchmarks`.

Every session installs the full pinned environment from `environment.lock` (hashes required) with uv,
then this package without dependencies, so a fresh machine needs only Python and nox.
"""

from __future__ import annotations

import os
import shutil

import nox

# uv when it is installed (fast), else the standard library's venv with pip: a plain `pip install nox` suffices
nox.options.default_venv_backend = "uv|venv"
nox.options.sessions = ["tests"]
PY = "3.11"


def _install(session: nox.Session) -> None:
    session.install("--require-hashes", "-r", "environment.lock")
    again = ["--reinstall-package", "bidiseg"] if session.venv_backend == "uv" else ["--force-reinstall"]
    session.install("--no-deps", "--no-build-isolation", *again, ".")


#: test processes (pytest-xdist): one per core, at most 4; each test module stays in one process (--dist loadfile)
WORKERS = max(1, min(4, os.cpu_count() or 1))


@nox.session(python=PY)
def tests(session: nox.Session) -> None:
    """The test suite (numerics, data layer, DEM smoke scenes), over WORKERS processes, printing its 15 slowest
    tests (where CI time goes); `nox -s tests -- -q` runs it in one."""
    _install(session)
    session.run("python", "-m", "pytest",
                *(session.posargs or ["-q", "-n", str(WORKERS), "--dist", "loadfile", "--durations=15"]))


@nox.session(python=PY)
def lint(session: nox.Session) -> None:
    _install(session)
    session.run("ruff", "check", "src", "tests", "benchmarks", "noxfile.py")


@nox.session(python=PY)
def benchmarks(session: nox.Session) -> None:
    """Speed as ratios against baselines measured in the same run; writes benchmarks/results/."""
    _install(session)
    for script in session.posargs or ["steady.py", "fitting.py"]:
        session.run("python", os.path.join("benchmarks", script))


def _book_source(posargs: list[str]) -> str:
    """The value of ``--source`` (``--source zenodo`` or ``--source=zenodo``) among the session's arguments."""
    for i, arg in enumerate(posargs):
        if arg.startswith("--source"):
            value = arg.partition("=")[2] or (posargs[i + 1] if i + 1 < len(posargs) else "")
            if value not in ("shipped", "cache", "zenodo"):
                raise SystemExit(f"build-book: --source must be shipped, cache or zenodo, got {value!r}")
            return value
    return "shipped"


@nox.session(name="build-book", python=PY)
def build_book(session: nox.Session) -> None:
    """The HTML report (book/_build/html): executes every page; -W turns warnings and failing cells into errors.

    Pages read their data through bidiseg.graph: a product missing from the archive fails the build naming the
    `bidiseg build` line that makes it; `nox -s build-book -- --regenerate` runs those simulations instead.
    `-- --source zenodo` builds from the paper's Zenodo record (BIDISEG_SOURCE, honoured by bidiseg.data.load;
    `--source cache`: the record's files already fetched, offline) into book/_build/source-zenodo/_build/html,
    with its own execution cache; what the record lacks is shown from data/ and said so in each page's banner."""
    _install(session)
    source = _book_source(session.posargs)
    env = {"BIDISEG_REGENERATE": "1"} if "--regenerate" in session.posargs else {}
    tree = "book"
    if source != "shipped":  # its own tree and execution cache: the shipped build's cached outputs are not reused
        env["BIDISEG_SOURCE"] = source
        tree = os.path.join("book", "_build", f"source-{source}")
    if os.environ.get("CI"):
        # execution mode is "cache" in book/_config.yml; in CI every page runs afresh (force)
        shutil.rmtree(os.path.join(tree, "_build", ".jupyter_cache"), ignore_errors=True)
    out = ["--path-output", tree] if tree != "book" else []
    session.run("jupyter-book", "build", "book", *out, "-W", "-n", "--keep-going", env=env)


@nox.session(name="book-check", python=PY)
def book_check(session: nox.Session) -> None:
    """Headless Chromium (Debian's, no browser download) opens every built page: no console errors, no request
    off the machine, figures present and not blank, math typeset; screenshots in book/_build/screenshots/."""
    _install(session)
    session.run("python", "tests/browser/check_book.py")
