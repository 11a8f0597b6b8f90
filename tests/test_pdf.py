"""The whole book as one PDF (``make pdf``, issue 28), checked with poppler's tools.

Run after ``make pdf`` (``make check-pdf`` does both). The PDF
(``_build/pdf/book.pdf``, or ``LQR_PDF``) is read with ``pdfinfo``,
``pdftotext``, ``pdfimages`` and ``pdftoppm`` (Debian: poppler-utils), next
to the single page it was printed from (``_build/singlehtml/book/index.html``,
or ``LQR_PDF_HTML``):

* a book's page count (and A4 pages);
* every chapter's number and title, in the order of the contents;
* no raw TeX in the text (``$``, ``\\(``, ``\\[``, ``\\frac``, ``\\begin``...):
  MathJax typeset every formula before printing. Lines of code blocks are
  left out (code may hold TeX strings, e.g. a matplotlib label);
* figures are vector: no colour raster image in the PDF beyond the raster
  figures of the page (the book's figures are SVG);
* every page renders to PNG with ``pdftoppm`` without an error.

Without poppler-utils (or without a built PDF) the tests skip locally and
FAIL under ``CI=true``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PDF = Path(os.environ.get("LQR_PDF") or ROOT / "_build" / "pdf" / "book.pdf").resolve()
SINGLE = Path(os.environ.get("LQR_PDF_HTML") or ROOT / "_build" / "singlehtml" / "book" / "index.html").resolve()
IN_CI = os.environ.get("CI", "").lower() == "true"
MIN_PAGES, MAX_PAGES = 100, 800

_RAW_TEX = re.compile(r"\$|\\[()\[\]]|\\(frac|begin|end|operatorname|mathbb|mathrm|top|sqrt|left|right|alpha|"
                      r"gamma|Sigma|Lambda|nabla|otimes|succ|le|ge|cdot|text|tfrac|dfrac)\b")


def _unavailable(msg):
    if IN_CI:
        pytest.fail(f"CI=true and {msg}")
    pytest.skip(msg)


def _tool(name):
    path = shutil.which(name)
    if path is None:
        _unavailable(f"no {name} (Debian: apt-get install poppler-utils); .ci/run installs it")
    return path


def _norm(text):
    return re.sub(r"\s+", " ", text.replace("\u00ad", "")).strip()


@pytest.fixture(scope="module")
def pdf():
    if not PDF.is_file():
        _unavailable(f"{PDF} is missing: run `make pdf` first")
    return PDF


@pytest.fixture(scope="module")
def page():
    pytest.importorskip("bs4", reason="beautifulsoup4 reads the single page")
    from bs4 import BeautifulSoup

    if not SINGLE.is_file():
        _unavailable(f"{SINGLE} is missing: run `make pdf` first")
    return BeautifulSoup(SINGLE.read_text(encoding="utf-8"), "html.parser")


@pytest.fixture(scope="module")
def text(pdf):
    res = subprocess.run([_tool("pdftotext"), "-enc", "UTF-8", str(pdf), "-"], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return res.stdout


def _chapters(page):
    """(number, title) of each chapter: the root toctree's documents, in order."""
    out = []
    for sec in page.select(".toctree-wrapper > section"):
        head = sec.find(["h1", "h2"])
        if head is None:
            continue
        num = head.select_one(".section-number")
        for a in head.select(".headerlink"):
            a.decompose()
        number = _norm(num.get_text()) if num else ""
        if num:
            num.decompose()
        out.append((number, _norm(head.get_text())))
    return out


def test_page_count_and_size(pdf):
    res = subprocess.run([_tool("pdfinfo"), str(pdf)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    pages = int(re.search(r"^Pages:\s+(\d+)", res.stdout, re.MULTILINE).group(1))
    print(f"{pdf}: {pages} pages, {pdf.stat().st_size / 1e6:.1f} MB")
    assert MIN_PAGES <= pages <= MAX_PAGES, f"{pages} pages: not a whole book ({MIN_PAGES}-{MAX_PAGES})"
    size = re.search(r"^Page size:\s+([\d.]+) x ([\d.]+) pts", res.stdout, re.MULTILINE)
    assert size and abs(float(size.group(1)) - 595) < 2 and abs(float(size.group(2)) - 842) < 2, \
        f"pages are not A4 (book.css @page): {size.group(0) if size else res.stdout}"


def test_every_chapter_is_there_numbered_and_in_order(page, text):
    chapters = _chapters(page)
    assert len(chapters) >= 10, f"the single page lists only {len(chapters)} chapters: {chapters}"
    flat = _norm(text)
    bad, where = [], -1
    for number, title in chapters:
        heading = f"{number} {title}".strip()
        at = flat.find(heading, where + 1)
        if at < 0:
            bad.append(f"chapter {heading!r} is not in the PDF's text" if title not in flat else
                       f"chapter {title!r} is in the PDF but not as the numbered heading {heading!r}")
            continue
        where = at
    numbered = [n for n, _ in chapters if n]
    assert len(numbered) >= len(chapters) - 4, f"chapters without numbers: {chapters}"
    assert not bad, "\n  ".join([f"{len(bad)} chapter(s) missing:"] + bad)


def test_no_raw_tex(page, text):
    code = " \n ".join(_norm(p.get_text()) for p in page.select("pre"))
    bad = []
    for line in text.splitlines():
        line = _norm(line)
        if not line or not _RAW_TEX.search(line):
            continue
        if line in code:
            continue  # a line of a code block (code may hold TeX in strings)
        bad.append(line[:120])
    assert not bad, f"{len(bad)} line(s) of the PDF show raw TeX:\n  " + "\n  ".join(bad[:40])


def test_figures_are_vector(pdf, page):
    res = subprocess.run([_tool("pdfimages"), "-list", str(pdf)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    rows = [r.split() for r in res.stdout.splitlines()[2:] if r.strip()]
    colour = [r for r in rows if len(r) > 5 and r[5] not in ("gray", "smask") and r[2] != "smask"]
    srcs = [img.get("src", "") for img in page.select("main img")]
    raster_figures = sum(1 for s in srcs if re.search(r"\.(png|jpe?g|gif)$", s, re.IGNORECASE))
    svg_figures = 0
    for src in srcs:
        if not src.lower().endswith(".svg"):
            continue
        svg_figures += 1
        # an SVG figure may embed rasters of its own (imshow, pcolormesh): they count as figures
        for base in (SINGLE.parent, SINGLE.parent.parent):
            if (base / src).is_file():
                raster_figures += (base / src).read_text(encoding="utf-8", errors="replace").count("<image")
                break
    assert svg_figures >= 10, f"only {svg_figures} SVG figures in the single page"
    assert len(colour) <= raster_figures, (
        f"{len(colour)} colour raster images in the PDF but {raster_figures} raster figures on the page "
        f"(a figure or an effect was rasterized): {[' '.join(r[:6]) for r in colour[:5]]}")


def test_every_page_renders(pdf):
    tmp = tempfile.mkdtemp(prefix="lqr-pdf-")
    try:
        res = subprocess.run([_tool("pdftoppm"), "-r", "24", "-png", str(pdf), f"{tmp}/p"],
                             capture_output=True, text=True, timeout=600)
        pngs = list(Path(tmp).glob("p-*.png"))
        info = subprocess.run([_tool("pdfinfo"), str(pdf)], capture_output=True, text=True, timeout=60).stdout
        pages = int(re.search(r"^Pages:\s+(\d+)", info, re.MULTILINE).group(1))
        errors = [ln for ln in res.stderr.splitlines() if "error" in ln.lower()]
        assert res.returncode == 0 and not errors, f"pdftoppm failed: {res.stderr[-2000:]}"
        assert len(pngs) == pages, f"{len(pngs)} PNGs for {pages} pages"
        assert all(p.stat().st_size > 200 for p in pngs), "an empty page image"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
