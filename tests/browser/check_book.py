"""Open every page of the built book in headless Chromium (Debian's /usr/bin/chromium, driven by Playwright) and
check: it loads with no console errors, no request leaves the machine, every figure image is present and not
blank, math is typeset (no raw \\( or $$ left), every figure and table page shows its provenance banner, and the API
reference (api.html) documents every module book/api.md names, with the signatures and Parameters sections of
:data:`API_SIGNATURES` rendered.
Pages checked: every top-level HTML page of the build but the generated indices (genindex, py-modindex, search);
api.html must be among them.  Saves a screenshot per page to book/_build/screenshots/.
Run by `nox -s book-check` after `nox -s build-book`."""

from __future__ import annotations

import http.server
import re
import sys
import threading
from functools import partial
from pathlib import Path

from playwright.sync_api import sync_playwright

BOOK = Path(__file__).resolve().parents[2] / "book"
HTML = BOOK / "_build" / "html"
#: generated index pages, not pages of the book
INDICES = ("genindex.html", "py-modindex.html", "search.html")
#: public functions and classes whose signature and Parameters section the API page must show
API_SIGNATURES = ("bidiseg.steady.solve", "bidiseg.steady.profile", "bidiseg.steady.Solver", "bidiseg.model.CubicFlux",
                  "bidiseg.model.segregation_flux", "bidiseg.transient.solve", "bidiseg.fitting.fit_profiles",
                  "bidiseg.coarse.profile_1d", "bidiseg.layers.classify", "bidiseg.rdf.compute",
                  "bidiseg.phase.surface_phase", "bidiseg.steadiness.rate_test", "bidiseg.data.load",
                  "bidiseg.jobs.emit")
SHOTS = HTML.parent / "screenshots"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

CHECK_JS = """() => {
  const imgs = [...document.querySelectorAll('main img, article img, .cell_output img')];
  const bad = [];
  for (const im of imgs) {
    if (!im.complete || im.naturalWidth < 50 || im.naturalHeight < 50) { bad.push(im.src.slice(-60)); continue; }
    const c = document.createElement('canvas'); c.width = 64; c.height = 64;
    const g = c.getContext('2d'); g.drawImage(im, 0, 0, 64, 64);
    const d = g.getImageData(0, 0, 64, 64).data; let mn = 255, mx = 0;
    for (let i = 0; i < d.length; i += 4) { const v = d[i] + d[i+1] + d[i+2]; mn = Math.min(mn, v); mx = Math.max(mx, v); }
    if (mx - mn < 30) bad.push('blank:' + im.src.slice(-60));
  }
  const text = document.querySelector('main') ? document.querySelector('main').innerText : document.body.innerText;
  const raw = /\\\\\\(|\\\\\\[|\\$\\$/.test(text);
  return {n_img: imgs.length, bad, raw_math: raw, mjx: document.querySelectorAll('mjx-container').length,
          provenance: /Provenance[.]/.test(text)};
}"""


API_JS = """(args) => {
  const modules = args.modules.filter(m => !document.getElementById('module-' + m));
  const signatures = [];
  for (const name of args.signatures) {
    const dt = document.getElementById(name);
    const dd = dt ? dt.nextElementSibling : null;
    if (!dt) signatures.push(name + ': absent');
    else if (!dt.innerText.includes(name + '(')) signatures.push(name + ': no signature');
    else if (!dd || !/Parameters/.test(dd.innerText)) signatures.push(name + ': no Parameters section');
  }
  return {modules, signatures, n_functions: document.querySelectorAll('dl.py.function').length,
          n_classes: document.querySelectorAll('dl.py.class').length};
}"""


def api_modules() -> list[str]:
    """The modules book/api.md documents (its ``automodule`` directives)."""
    return re.findall(r"^\.\. automodule:: (\S+)", (BOOK / "api.md").read_text(), flags=re.MULTILINE)


def api_problems(page) -> tuple[list[str], str]:
    """What the rendered API page lacks, and a summary of what it documents."""
    res = page.evaluate(API_JS, {"modules": api_modules(), "signatures": list(API_SIGNATURES)})
    problems = [f"module {m} not documented" for m in res["modules"]] + res["signatures"]
    if res["n_functions"] < 50:
        problems.append(f"only {res['n_functions']} functions documented")
    return problems, f"{res['n_functions']} functions, {res['n_classes']} classes"


def main() -> int:
    pages = sorted(p for p in HTML.glob("*.html") if p.name not in INDICES)
    if not pages:
        print(f"no built pages under {HTML}: run `nox -s build-book` first")
        return 1
    if not (HTML / "api.html").exists():
        print(f"no API reference ({HTML / 'api.html'}): is api in book/_toc.yml?")
        return 1
    SHOTS.mkdir(parents=True, exist_ok=True)
    handler = partial(http.server.SimpleHTTPRequestHandler, directory=str(HTML))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    base = f"http://127.0.0.1:{server.server_address[1]}/"
    failures = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        for page_file in pages:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            errors, outside = [], []
            page.on("console", lambda m, e=errors: e.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda exc, e=errors: e.append(str(exc)))
            local = (base, "data:", "blob:", "about:")
            page.on("request", lambda r, o=outside, lc=local: o.append(r.url) if not r.url.startswith(lc) else None)
            page.goto(base + page_file.name, wait_until="networkidle")
            page.wait_for_timeout(1500)  # MathJax typesets asynchronously
            res = page.evaluate(CHECK_JS)
            status, api = api_problems(page) if page_file.name == "api.html" else ([], "")
            page.screenshot(path=str(SHOTS / (page_file.stem + ".png")), full_page=True)
            page.close()
            if errors:
                status.append(f"console errors {errors[:3]}")
            if outside:
                status.append(f"requests leaving the machine {outside[:3]}")
            if res["bad"]:
                status.append(f"missing/blank images {res['bad']}")
            if page_file.stem.startswith(("fig", "table")) and not res["provenance"]:
                status.append("no provenance banner (where its data came from)")
            if res["raw_math"]:
                status.append("raw TeX left on the page (math not typeset)")
            print(f"{'FAIL' if status else 'ok  '} {page_file.name}: {res['n_img']} images, {res['mjx']} typeset formulae"
                  + (f", {api}" if api else "") + ("; " + "; ".join(status) if status else ""))
            if status:
                failures.append(page_file.name)
        browser.close()
    server.shutdown()
    print(f"{len(pages) - len(failures)} passed, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
