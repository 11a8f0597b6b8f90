"""Print the single-page book (``jupyter-book build --builder singlehtml``) to one PDF.

    python book/_ext/print_pdf.py [SINGLEHTML_PAGE] [OUT.pdf]

Defaults: ``_build/singlehtml/book/index.html`` -> ``_build/pdf/book.pdf``.
``make pdf`` runs it after the singlehtml build, which reuses the HTML
build's doctrees (no notebook runs again).

The page is opened in the headless Chromium that ``tests/test_html.py``
drives (book/_ext/chromium.py), and printed with the print rules of
``book/_static/book.css`` (no sidebars, navigation or buttons; a chapter per
new page; code wrapped; wide equations shrunk to the line). Before printing
it waits for MathJax to typeset every formula and for every figure to load,
opens the solution dropdowns (a printed book has no clicks), and puts a
table of contents (the root's toctree, which singlehtml prints in the
preface). The PDF gets bookmarks (its outline) from the headings and
page numbers in the footer. Figures are the pages' SVGs, so they stay vector.
"""

from __future__ import annotations

import base64
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from chromium import Chromium  # noqa: E402  (the driver shared with the tests)

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "_build" / "singlehtml" / "book" / "index.html"
OUT = ROOT / "_build" / "pdf" / "book.pdf"
TYPESET_TIMEOUT = 300.0   # seconds for MathJax on the whole book
OUTLINE = os.environ.get("LQR_PDF_OUTLINE", "1") == "1"   # PDF bookmarks from the headings
TAGGED = os.environ.get("LQR_PDF_TAGGED", "0") == "1"     # a tagged (accessible) PDF: slow

_PREPARE = r"""
(async () => {
  const t0 = Date.now();
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  while (!(window.MathJax && MathJax.startup && MathJax.startup.promise) && Date.now() - t0 < 60000)
    await sleep(100);
  if (window.MathJax && MathJax.startup) await MathJax.startup.promise;
  if (document.fonts) await document.fonts.ready;
  const imgs = [...document.images];
  await Promise.all(imgs.map(i => i.complete ? null : new Promise(r => { i.onload = i.onerror = r; })));
  // solutions open (a printed book has no clicks); "show code" cells stay closed, as on the pages
  document.querySelectorAll('.solution details, details.solution').forEach(d => d.open = true);
  document.querySelectorAll('.solution.toggle-hidden, .solution .toggle-hidden')
    .forEach(e => e.classList.remove('toggle-hidden'));
  // the contents: singlehtml prints the root's toctree (chapters with their numbers) in the preface
  const chapters = document.querySelectorAll('.toctree-wrapper > section').length;
  await sleep(500);
  return {ms: Date.now() - t0, typeset: document.querySelectorAll('mjx-container').length,
          errors: document.querySelectorAll('mjx-merror, [data-mjx-error]').length,
          images: imgs.length, broken: imgs.filter(i => !i.naturalWidth).map(i => i.src).slice(0, 5),
          chapters};
})()
"""

_FOOTER = ('<div style="width:100%;font-size:8px;color:#555;text-align:center;">'
           '<span class="pageNumber"></span></div>')


def _at_asset_root(page):
    """The page where its relative links resolve.

    The root document is ``book/index``, so singlehtml writes the page to
    ``book/index.html`` but links its ``_static``/``_images`` as if it stood
    in the output root: a copy there (``book.html``) loads everything.
    """
    if (page.parent / "_static").is_dir() or not (page.parent.parent / "_static").is_dir():
        return page
    copy = page.parent.parent / "book.html"
    copy.write_bytes(page.read_bytes())
    return copy


def print_pdf(page=PAGE, out=OUT, log=print):
    page, out = Path(page).resolve(), Path(out).resolve()
    if not page.is_file():
        raise FileNotFoundError(f"{page} is missing: build it with `make pdf` (the singlehtml builder)")
    out.parent.mkdir(parents=True, exist_ok=True)
    page = _at_asset_root(page)
    t0 = time.monotonic()
    with Chromium(width=1280, height=900, timeout=TYPESET_TIMEOUT) as dt:
        session, target = dt.open_page(page.as_uri(), width=1280, height=900, domains=("Page", "Runtime"))
        dt.call("Emulation.setEmulatedMedia", session, media="print")
        info = dt.evaluate(session, _PREPARE, timeout=TYPESET_TIMEOUT)
        log(f"typeset {info['typeset']} formulas ({info['errors']} errors), {info['images']} images, "
            f"{info['chapters']} chapters in the contents, in {info['ms'] / 1000:.1f} s")
        if info["errors"] or info["broken"]:
            raise RuntimeError(f"MathJax errors or broken images in the single page: {info}")
        pdf = dt.call("Page.printToPDF", session, timeout=TYPESET_TIMEOUT, printBackground=True,
                      preferCSSPageSize=True, displayHeaderFooter=True, headerTemplate="<div></div>",
                      footerTemplate=_FOOTER, generateDocumentOutline=OUTLINE, generateTaggedPDF=TAGGED,
                      transferMode="ReturnAsBase64")
        out.write_bytes(base64.b64decode(pdf["data"]))
        dt.close_page(target)
    log(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) in {time.monotonic() - t0:.1f} s")
    return out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    page = Path(argv[0]) if argv else PAGE
    out = Path(argv[1]) if len(argv) > 1 else OUT
    print_pdf(page, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
