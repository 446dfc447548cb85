"""Open every page of the built book in headless Chromium (Debian's /usr/bin/chromium, driven by Playwright) and
check: it loads with no console errors, no request leaves the machine, every figure image is present and not
blank, math is typeset (no raw \\( or $$ left), every figure and table page shows its provenance banner.
Saves a screenshot per page to book/_build/screenshots/.
Run by `nox -s book-check` after `nox -s build-book`."""

from __future__ import annotations

import http.server
import sys
import threading
from functools import partial
from pathlib import Path

from playwright.sync_api import sync_playwright

HTML = Path(__file__).resolve().parents[2] / "book" / "_build" / "html"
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


def main() -> int:
    pages = sorted(p for p in HTML.glob("*.html") if p.name not in ("genindex.html", "search.html"))
    if not pages:
        print(f"no built pages under {HTML}: run `nox -s build-book` first")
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
            page.screenshot(path=str(SHOTS / (page_file.stem + ".png")), full_page=True)
            page.close()
            status = []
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
                  + ("; " + "; ".join(status) if status else ""))
            if status:
                failures.append(page_file.name)
        browser.close()
    server.shutdown()
    print(f"{len(pages) - len(failures)} passed, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
