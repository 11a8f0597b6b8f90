"""The built book, checked as a reader sees it (issue 19).

Run after ``make book`` (``make check-html`` does both). Every page of
``_build/html`` gets three tests, so one bad page never hides another:

``test_static[page]``  (bs4, no browser)
    internal links and ``#anchors`` resolve; no raw TeX (``$``, ``\\(``,
    ``\\texttt``...) or Markdown table text (``|---|``) in the HTML text; no
    stderr output block; no raw repr in an output (``np.float64(``,
    ``tensor(``, ``History(``, ``array(``, dicts of floats, 13+-digit floats,
    ``nan``, ``/tmp/ipykernel`` paths, timing lines); no "0e+00" prose; no
    visible code cell over 20 lines, no visible ``glue(``/``assert``/thread
    setup outside solutions, no library docstring shown; exercises are
    sphinx-exercise admonitions labelled ``ex-...`` with a (★) difficulty and
    no code cell sits right after a solution; headings at most 3 levels.

``test_browser[1280-page]`` and ``test_browser[390-page]``  (headless Chromium)
    MathJax typeset everything, no error node, no raw delimiter left; no
    display equation wider than its box at 1280 px, and at 390 px a wide one
    must scroll (overflow-x auto) with the book's cue (book.css) and a
    scrollbar that does not hide (book.js marks the box ``lqr-scrolls``,
    book.css draws its track and thumb); at 390 px no inline formula wider
    than the text column (it can neither scroll nor wrap: each offender is
    listed with its TeX); equation numbers never overlap their equation; no
    code or output block wider than its box at 1280 px, and at 390 px it
    scrolls with the cue and the scrollbar; solution
    outputs are hidden until the dropdown is opened; figure text at least
    9 px on screen, and at 390 px every piece of it, sub- and superscripts
    included, at least 8 px (SVG: every ``<text>`` and ``<tspan>``, text kept as text; PNG:
    must be at least 2x its displayed width, and 10-pt text at its dpi must
    come out >= 9 px); images load and have alt text; no console error or
    script error; no request leaves ``file://``; no sideways page scroll (at
    390 px: the page no wider than the device, which a phone would zoom out); no
    table wider than its column at 1280 px; the dark-mode switch is hidden
    and the page is light.

Each test collects every problem of its page and fails once with the full
list. The shell checks (links, console, requests, images, page width) and
the chapter-content checks are both in these tests; ``-k static`` or
``-k "browser and 390"`` selects.

Check one or a few pages::

    LQR_HTML_PAGES=pendulum,building .venv/bin/python -m pytest tests/test_html.py

(names are page stems or paths relative to ``_build/html``, e.g.
``book/lqr``). ``LQR_HTML_DIR=DIR`` checks another built tree (the defect
injection of the closing note uses it). ``LQR_HTML_SCREENSHOTS=DIR`` saves a
screenshot of every page at both widths. Without Chromium (or without a
built book) the tests skip locally and FAIL under ``CI=true``. One browser
per pytest process; with ``-n 2`` (pytest-xdist) each worker has its own.
"""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.parse
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "book" / "_ext"))
from chromium import DevTools, find_chromium  # noqa: E402  (book/_ext is on sys.path only from here)

HTML = Path(os.environ.get("LQR_HTML_DIR") or ROOT / "_build" / "html").resolve()
WIDTHS = (1280, 390)
HEIGHT = 900
PAGE_TIMEOUT = 60.0
MIN_FIGURE_TEXT_PX = 9.0
# On a phone (390 px) every piece of figure text, sub- and superscripts (tick
# exponents, label subscripts) included, must be at least this large.
MIN_PHONE_TEXT_PX = 8.0
PNG_ASSUMED_PT = 10.0     # matplotlib's default text size, for PNGs we cannot read
MAX_VISIBLE_CELL_LINES = 20
IN_CI = os.environ.get("CI", "").lower() == "true"


def _unavailable(msg):
    """Skip locally, fail under CI=true (CI must really look at the book)."""
    if IN_CI:
        pytest.fail(f"CI=true and {msg}")
    pytest.skip(msg)


_REDIRECT = re.compile(r'^\s*<meta http-equiv="Refresh" content="0; url=([^"]+)"', re.IGNORECASE)


def _all_pages():
    if not (HTML / "index.html").is_file():
        return []
    skip = {"_static", "_sources", "_images", "_modules"}
    pages = sorted(p for p in HTML.rglob("*.html") if not skip.intersection(p.relative_to(HTML).parts))
    wanted = [w.strip().removesuffix(".html") for w in os.environ.get("LQR_HTML_PAGES", "").split(",")
              if w.strip()]
    if wanted:
        pages = [p for p in pages
                 if any(w in (p.stem, str(p.relative_to(HTML).with_suffix(""))) for w in wanted)]
    return pages


def _page_ids():
    pages = _all_pages()
    return [str(p.relative_to(HTML).with_suffix("")) for p in pages] or ["<no built book>"]


PAGES = _page_ids()


def _page(name):
    if name == "<no built book>":
        _unavailable(f"the book is not built ({HTML / 'index.html'} is missing, or LQR_HTML_PAGES "
                     "matched nothing): run `make book` first")
    return HTML / f"{name}.html"


def _is_chapter(page):
    return page.parent.name == "book" and page.stem not in ("search", "genindex")


# --------------------------------------------------------------------------
# static checks (bs4)
# --------------------------------------------------------------------------

# a Markdown table rule: |---| or, after smart quotes, |—| / |–|
_TABLE_RULE = re.compile(r"\|\s*:?(-{3,}|[\u2014\u2013]{1,3}):?\s*\|")
_RAW_TEX = [
    (re.compile(r"\$"), "raw `$` (math not typeset, or a literal dollar)"),
    (re.compile(r"\\[()\[\]]"), r"raw `\(`/`\[` delimiter"),
    (re.compile(r"\\(texttt|textbf|emph|mathrm|frac|top|sqrt|operatorname)\b"), "raw TeX command"),
    (_TABLE_RULE, "raw Markdown table text `|---|`"),
]
_RAW_OUTPUT = [
    (re.compile(r"\bnp\.(float|int|complex|bool_|str_)\w*\("), "numpy scalar repr `np.float64(...)`"),
    (re.compile(r"\btensor\("), "torch repr `tensor(...)`"),
    (re.compile(r"\barray\(\["), "numpy repr `array([...])`"),
    (re.compile(r"\b[A-Z]\w+\(\w+=[^)]{0,80}"), "dataclass/namedtuple repr `Name(field=...)`"),
    (re.compile(r"\{['\"][^'\"]+['\"]:\s*[-+]?\d"), "dict repr"),
    (re.compile(r"\d\.\d{12,}"), "float printed with 13+ digits"),
    (re.compile(r"(?<![\w.])-?nan(?![\w(])", re.IGNORECASE), "`nan` in an output"),
    (re.compile(r"/tmp/ipykernel|site-packages/"), "a file path from the kernel (a warning?)"),
    (re.compile(r"\b\w*(Warning|Error)\b:"), "a warning or error message"),
    (re.compile(r"\b\d+(\.\d+)?\s?(s|ms|sec|seconds)\b(?!\w)"), "timing chatter"),
    (re.compile(r"\$"), "`$` in an output (TeX in a print?)"),
]
_PROSE = [
    (re.compile(r"\b0(\.0+)?e[+-]?0+\b"), "a zero written as `0e+00` (say 'agree to rounding (< 1e-15)')"),
    (re.compile(r"(?<![\w./])\d\.\d{7,}"), "a number with 8+ digits in the prose"),
    (re.compile(r"\bnp\.float64\(|\btensor\("), "a raw repr in the prose"),
]
_PLUMBING = re.compile(
    r"^\s*(glue\(|assert\b|torch\.set_num_threads|np\.random\.seed|torch\.manual_seed)", re.MULTILINE)
_DOCSTRING = re.compile(r"^\s*(Parameters|Returns|Raises)\n\s*-{4,}", re.MULTILINE)
_DIFFICULTY = re.compile(r"\((\u2605{1,3})\)\s*\)?\s*$")


def _text(el):
    return el.get_text()


def _static_problems(page):
    from bs4 import BeautifulSoup

    html = page.read_text(encoding="utf-8", errors="replace")
    redirect = _REDIRECT.match(html[:300])
    if redirect:
        return [] if (page.parent / redirect.group(1)).is_file() else [
            f"redirects to a missing page: {redirect.group(1)}"]
    soup = BeautifulSoup(html, "html.parser")
    bad = _link_problems(soup, page)
    if not _is_chapter(page) and page.stem != "index":
        return bad
    main = soup.find("main") or soup.body or soup
    for check in (_prose_problems, _output_problems, _code_problems, _exercise_problems, _heading_problems):
        bad += check(main)
    return list(dict.fromkeys(bad))


def _link_problems(soup, page):
    """Links to missing files, or to missing anchors of the book's pages."""
    bad = []
    for a in soup.find_all("a", href=True):
        url = urllib.parse.urlsplit(a["href"])
        if url.scheme or url.netloc:
            continue  # external links may be shown; nothing is fetched
        target = (page.parent / urllib.parse.unquote(url.path)).resolve() if url.path else page
        if target.is_dir():
            target = target / "index.html"
        if not target.exists():
            bad.append(f"link to a missing file: {a['href']}")
            continue
        frag = urllib.parse.unquote(url.fragment)
        if frag and target.suffix == ".html":
            ids = _ids_of(target)
            if frag not in ids:
                bad.append(f"link to a missing anchor: {a['href']}")
    return bad


def _prose_problems(main):
    """Raw TeX / Markdown in the text (math is in span/div.math, code in pre)."""
    from bs4 import BeautifulSoup

    bad = []
    prose = BeautifulSoup(str(main), "html.parser")
    for el in prose.select("pre, code, script, style, .math, .cell_output, .highlight, math, "
                           ".headerlink, .toctree-wrapper"):
        el.decompose()
    text = prose.get_text(" ")
    for pat, what in _RAW_TEX + _PROSE:
        m = pat.search(text)
        if m:
            bad.append(f"{what}: ...{text[max(0, m.start() - 40):m.end() + 40].strip()!r}...")
    return bad


def _output_problems(main):
    """stderr blocks, raw Markdown tables and raw reprs in the cells' outputs."""
    bad = []
    for out in main.select(".cell_output .output.stderr, .cell_output .stderr"):
        bad.append(f"stderr output block: {_text(out).strip()[:100]!r}")
    for out in main.select(".cell_output"):
        m = _TABLE_RULE.search(_text(out))
        if m:
            bad.append(f"output shows a raw Markdown table (render it with a real table): {_text(out).strip()[:60]!r}")
    for out in main.select(".cell_output pre, .cell_output .output.text_plain, .cell_output .output.stream"):
        t = _text(out)
        for pat, what in _RAW_OUTPUT:
            m = pat.search(t)
            if m:
                bad.append(f"output has {what}: {t[max(0, m.start() - 30):m.end() + 30].strip()!r}")
    return bad


def _code_problems(main):
    """Visible code: long cells, plumbing, cells outside their solution, docstrings shown."""
    bad = []
    for cell in main.select("div.cell"):
        prev = cell.find_previous_sibling()
        if prev is not None and ("solution" in prev.get("class", []) or "dropdown" in prev.get("class", [])):
            bad.append(f"a code cell right after a solution dropdown sits outside it (use solution-start/"
                       f"solution-end): {_text(cell).strip()[:60]!r}")
        inp = cell.select_one("div.cell_input")
        if inp is None or inp.find_parent("details") is not None or "tag_hide-input" in cell.get("class", []):
            continue
        src = _text(inp.select_one("pre") or inp)
        n = len(src.rstrip("\n").splitlines())
        head = src.strip().splitlines()[0][:60] if src.strip() else ""
        if n > MAX_VISIBLE_CELL_LINES:
            bad.append(f"visible code cell of {n} lines (max {MAX_VISIBLE_CELL_LINES}): {head!r}")
        if cell.find_parent(class_="solution") is None and _PLUMBING.search(src):
            line = _PLUMBING.search(src).group(0).strip()
            bad.append(f"visible plumbing `{line}` in a shown cell (tag it remove-input/remove-cell): {head!r}")
    for block in main.select("div.highlight pre"):
        if block.find_parent(class_="cell") is None and _DOCSTRING.search(_text(block)):
            bad.append(f"library code shown with its docstring: {_text(block).strip()[:60]!r}")
    return bad


def _exercise_problems(main):
    """Exercises and solutions that are not sphinx-exercise's, or lack a label or a difficulty."""
    bad = []
    for p in main.select("p"):
        strong = p.find(["strong", "b"])
        if strong is not None and p.contents and p.contents[0] == strong and \
                (re.match(r"\s*(Exercise|Solution)\b", strong.get_text())
                 or (p.find_parent(class_=["exercise", "solution"]) is None
                     and any((sec.get("id") or "").startswith("exercise") for sec in p.find_parents("section")))):
            bad.append(f"exercise/solution as a bold paragraph, not sphinx-exercise: {strong.get_text()[:50]!r}")
    for ex in main.select("div.exercise"):
        title = ex.select_one(".admonition-title")
        title = title.get_text(" ", strip=True) if title else ""
        if not (ex.get("id") or "").startswith("ex-"):
            bad.append(f"exercise without an `ex-<chapter>-<short>` label: {title!r}")
        if not _DIFFICULTY.search(title):
            bad.append(f"exercise title without a (★)/(★★)/(★★★) suffix: {title!r}")
    return bad


def _heading_problems(main):
    """Headings deeper than three levels."""
    return [f"heading {h.name} (more than 3 levels): {h.get_text(' ', strip=True)[:60]!r}"
            for h in main.select("h4, h5, h6")]


_IDS = {}


def _ids_of(path):
    if path not in _IDS:
        text = path.read_text(encoding="utf-8", errors="replace")
        _IDS[path] = set(re.findall(r'\b(?:id|name)="([^"]+)"', text))
    return _IDS[path]


@pytest.mark.parametrize("name", PAGES)
def test_static(name):
    pytest.importorskip("bs4", reason="beautifulsoup4 is needed for the static checks")
    page = _page(name)
    bad = _static_problems(page)
    assert not bad, f"{name}: {len(bad)} problem(s):\n  " + "\n  ".join(bad)


# --------------------------------------------------------------------------
# browser checks (headless Chromium over the DevTools protocol)
# --------------------------------------------------------------------------


@pytest.fixture(scope="session")
def browser():
    try:
        import websocket  # noqa: F401
    except ImportError:
        _unavailable("websocket-client is not installed (needed to drive Chromium)")
    exe = find_chromium()
    if exe is None:
        _unavailable("no Chromium on this machine (Debian: apt-get install chromium); .ci/run installs it")
    profile = tempfile.mkdtemp(prefix="lqr-chromium-")
    # Off the network and out of first-run work; --remote-debugging-port=0
    # picks a free port and writes it to DevToolsActivePort in the profile.
    proc = subprocess.Popen(
        [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--hide-scrollbars", "--allow-file-access-from-files",
         f"--window-size={WIDTHS[0]},{HEIGHT}", "--remote-debugging-port=0", "--remote-allow-origins=*",
         f"--user-data-dir={profile}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    port_file = Path(profile) / "DevToolsActivePort"
    deadline = time.monotonic() + 60
    while not port_file.is_file() or len(port_file.read_text().split()) < 2:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"Chromium ({exe}) did not start its DevTools endpoint")
        time.sleep(0.1)
    port, path = port_file.read_text().split()[:2]
    dt = DevTools(f"ws://127.0.0.1:{port}{path}", timeout=PAGE_TIMEOUT)
    try:
        yield dt
    finally:
        dt.close()
        proc.kill()
        proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


# One script gathers everything the checks need from a loaded page.
_INSPECT = r"""
(async () => {
  const t0 = Date.now();
  const hasMath = document.querySelector('.math') !== null;
  while (hasMath && !(window.MathJax && MathJax.startup && MathJax.startup.promise) && Date.now() - t0 < 20000)
    await new Promise(r => setTimeout(r, 50));
  if (hasMath && window.MathJax && MathJax.startup) await MathJax.startup.promise;
  if (document.fonts) await document.fonts.ready;
  // closed <details> keep a layout box in Chromium (content-visibility), so
  // ask checkVisibility and look for a closed <details> around the element
  const visible = e => { const b = e.getBoundingClientRect(); return b.width > 0 && b.height > 0 &&
                         getComputedStyle(e).visibility !== 'hidden' && !e.closest('details:not([open])') &&
                         (!e.checkVisibility ||
                          e.checkVisibility({opacityProperty: true, visibilityProperty: true})); };
  const short = e => (e.innerText || e.textContent || '').replace(/\s+/g, ' ').trim().slice(0, 70);
  const main = document.querySelector('main') || document.body || document.documentElement;

  // 1. solutions, before anything is opened: their outputs must be hidden
  const openSolutionOutputs = [...main.querySelectorAll('.solution .cell_output, .solution .output')]
    .filter(visible).map(short);

  // code hidden behind "show code" is not checked for width (it scrolls, with
  // the cue); solutions are meant to be read, so theirs is
  main.querySelectorAll('pre').forEach(p => { if (!visible(p) && !p.closest('.solution'))
    p.dataset.lqrHidden = '1'; });
  // open every dropdown / toggle so hidden code and figures are measured too
  main.querySelectorAll('details').forEach(d => d.open = true);
  main.querySelectorAll('.toggle-hidden').forEach(e => e.classList.remove('toggle-hidden'));
  main.querySelectorAll('.dropdown.toggle-hidden, .admonition.toggle-hidden')
    .forEach(e => e.classList.remove('toggle-hidden'));
  await new Promise(r => setTimeout(r, 100));
  // the book's scroll cues (book.js) measure the boxes again, as on a reader's toggle or resize
  if (window.lqrScrollCues) window.lqrScrollCues();
  const imgs = [...document.images];
  await Promise.all(imgs.map(i => i.complete ? null : new Promise(r => { i.onload = i.onerror = r; })));

  // 2. raw TeX left in the text after typesetting
  const clone = main.cloneNode(true);
  clone.querySelectorAll('pre, code, script, style, mjx-container, .highlight, .cell_output, mjx-assistive-mml')
    .forEach(e => e.remove());
  const text = clone.textContent;
  const raw = [];
  for (const pat of ['$', '\\(', '\\[']) if (text.includes(pat)) raw.push(pat);

  // 3. display math
  const cueOf = e => { const s = getComputedStyle(e);
    return {scrolls: ['auto', 'scroll'].includes(s.overflowX), cue: s.backgroundImage !== 'none' &&
            s.backgroundAttachment.includes('local'),
            // the scrollbar that does not hide (book.js marks the box, book.css draws track and thumb)
            bar: e.classList.contains('lqr-scrolls') && s.backgroundImage.split('linear-gradient').length > 4}; };
  const texOf = c => { try { const items = MathJax.startup.document.getMathItemsWithin(c);
    return items.length ? items[0].math : ''; } catch (e) { return ''; } };
  const math = [];
  main.querySelectorAll('div.math mjx-container, mjx-container[display="true"]').forEach(c => {
    if (!visible(c)) return;
    const box = c.getBoundingClientRect();
    const parent = c.parentElement.getBoundingClientRect();
    const inner = c.querySelector('mjx-math');
    const content = inner ? inner.getBoundingClientRect() : box;
    const eqno = c.parentElement.querySelector(':scope > .eqno');
    let overlap = false;
    if (eqno) { const n = eqno.getBoundingClientRect();
      overlap = n.left < Math.min(box.right, content.right) - 1 && n.right > Math.max(box.left, content.left) + 1; }
    math.push({text: (c.querySelector('mjx-assistive-mml') || c).textContent.replace(/\s+/g, ' ').slice(0, 70),
               tex: texOf(c).trim().replace(/\s+/g, ' ').slice(0, 100),
               over: c.scrollWidth - c.clientWidth, width: c.clientWidth, need: c.scrollWidth,
               outOfParent: box.right - parent.right, overlap, ...cueOf(c)});
  });

  // 3b. inline math wider than the text column (it cannot scroll: it is cut or widens the page)
  const column = (main.querySelector('article.bd-article, article') || main).getBoundingClientRect();
  const inline = [];
  main.querySelectorAll('mjx-container:not([display="true"])').forEach(c => {
    if (!visible(c) || c.closest('div.math, .cell_output, pre, table')) return;
    const box = c.getBoundingClientRect();
    const block = c.closest('p, li, dd, dt, td, th, .admonition, figcaption, section') || main;
    const room = Math.min(column.width, block.getBoundingClientRect().width);
    const fits = box.width <= room + 1 && box.right <= column.right + 1;
    // book.js makes a formula wider than its line a box that scrolls (with the cue and the bar)
    // (an inline box has no clientWidth: only a formula book.js made a box can scroll)
    const over = c.classList.contains('lqr-wide-inline') ? c.scrollWidth - c.clientWidth : 0;
    if (fits && over <= 1) return;
    const adm = c.closest('.admonition');
    const sec = c.closest('section');
    const head = adm ? adm.querySelector('.admonition-title')
                     : sec && sec.querySelector(':scope > h1, :scope > h2, :scope > h3');
    inline.push({fits, over, ...cueOf(c), tex: texOf(c).trim().replace(/\s+/g, ' '), width: Math.round(box.width),
                 room: Math.round(room), where: head ? short(head).replace(/#$/, '').slice(0, 60) : '',
                 section: ((c.closest('section[id]:not(.solution-content):not(.exercise-content)')
                            || sec || {}).id || '')});
  });

  // 4. code and output blocks
  const pres = [];
  main.querySelectorAll('pre').forEach(p => {
    if (!visible(p) || p.dataset.lqrHidden) return;
    const where = p.closest('.cell_output') ? 'output' : 'code';
    pres.push({where, over: p.scrollWidth - p.clientWidth, width: p.clientWidth, need: p.scrollWidth,
               text: short(p), ...cueOf(p)});
  });

  // 5. tables (at 1280 px)
  const wide = [];
  main.querySelectorAll('table').forEach(t => {
    const box = t.closest('.pst-scrollable-table-container, .table-wrapper') || t.parentElement;
    if (t.scrollWidth > box.clientWidth + 2)
      wide.push({text: short(t), table: t.scrollWidth, column: box.clientWidth});
  });

  // 6. images: size on screen (text size is computed in Python from the file)
  const images = imgs.filter(i => main.contains(i)).map(i => ({src: i.currentSrc || i.src,
    shown: i.getBoundingClientRect().width, natural: i.naturalWidth, ok: i.complete && i.naturalWidth > 0,
    alt: i.alt || ''}));

  const toggles = [...document.querySelectorAll('.theme-switch-button')].filter(visible).length;
  const searchBoxes = [...document.querySelectorAll('input[type=search], .search-button, .search-button-field')]
    .filter(e => e.offsetParent !== null && e.getBoundingClientRect().width > 0).length;
  return {
    hasMath, typeset: document.querySelectorAll('mjx-container').length,
    mathErrors: document.querySelectorAll('mjx-merror, [data-mjx-error]').length,
    isSearchPage: location.pathname.endsWith('/search.html'),
    raw, math, inline, pres, wide, images, openSolutionOutputs, toggles, searchBoxes,
    theme: document.documentElement.dataset.theme || '',
    pageWidth: document.documentElement.scrollWidth, viewWidth: window.innerWidth,
  };
})()
"""

_RESULTS = {}


def _load(dt, page, width):
    key = (page, width)
    if key in _RESULTS:
        return _RESULTS[key]
    target = dt.call("Target.createTarget", url="about:blank")["targetId"]
    session = dt.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
    try:
        for domain in ("Page", "Runtime", "Log", "Network"):
            dt.call(f"{domain}.enable", session)
        dt.call("Emulation.setDeviceMetricsOverride", session, width=width, height=HEIGHT,
                deviceScaleFactor=1, mobile=width < 600)
        dt.events = [e for e in dt.events if e.get("sessionId") != session]
        dt.call("Page.navigate", session, url=page.as_uri())
        dt.wait_for("Page.loadEventFired", session)
        info = dt.evaluate(session, _INSPECT)
        shots = os.environ.get("LQR_HTML_SCREENSHOTS")
        if shots:
            out = Path(shots) / f"{width}" / (str(page.relative_to(HTML)).replace(os.sep, "__") + ".png")
            out.parent.mkdir(parents=True, exist_ok=True)
            png = dt.call("Page.captureScreenshot", session, format="png", captureBeyondViewport=False)
            out.write_bytes(base64.b64decode(png["data"]))
        events = [e for e in dt.events if e.get("sessionId") == session]
    finally:
        dt.call("Target.closeTarget", targetId=target)
        dt.events = [e for e in dt.events if e.get("sessionId") != session]
    _RESULTS[key] = (info, events)
    return info, events


def _svg_min_text(path):
    """Smallest text of an SVG figure: (size in user units, viewBox width, #texts, text-as-paths).

    The size of one ``<text>`` is its main line: the largest font size among
    it and its ``<tspan>``s (matplotlib writes mathtext as tspans; sub- and
    superscripts such as the exponent of a ``10^{-3}`` tick may be smaller).
    """
    try:
        raw = path.read_text(encoding="utf-8", errors="replace")
        root = ET.fromstring(raw.encode())
    except (ET.ParseError, OSError, ValueError):
        return None
    vb = (root.get("viewBox") or "").split()
    width = float(vb[2]) if len(vb) == 4 else float(re.sub(r"[a-z]+$", "", root.get("width", "0")) or 0)

    def size_of(el):
        m = re.search(r"font(?:-size)?\s*:\s*(?:[a-z]+\s+)*([\d.]+)(px|pt)?", el.get("style", ""))
        if m:
            return float(m.group(1)) * (4 / 3 if m.group(2) == "pt" else 1)
        return float(re.sub(r"[a-z]+$", "", el.get("font-size", "0")) or 0)

    sizes, every = [], []
    for el in root.iter():
        if el.tag.rsplit("}", 1)[-1] != "text":
            continue
        # mathtext draws a radical or a big delimiter as a glyph of a STIX "Size" font, scaled
        # to the formula: a drawing, not text to read (its nominal size may be small)
        own = [size_of(el)] + [size_of(t) for t in el.iter() if t.tag.rsplit("}", 1)[-1] == "tspan"
                               and (t.text or "").strip() and "STIXSize" not in t.get("style", "")]
        own = [x for x in own if x > 0]
        if own and "".join(el.itertext()).strip():
            sizes.append(max(own))
            every.append(min(own))
    # svg.fonttype = "path" (matplotlib's default) stores glyphs as <path id="DejaVuSans-...">
    glyph_paths = not sizes and re.search(r'<path id="(DejaVu|STIX|Cm|cm)', raw) is not None
    return (min(sizes) if sizes else None), width, len(sizes), glyph_paths, (min(every) if every else None)


def _image_problems(images, width):
    bad = []
    for im in images:
        src = im["src"]
        name = urllib.parse.unquote(urllib.parse.urlsplit(src).path).rsplit("/", 1)[-1]
        if not im["ok"]:
            bad.append(f"image did not load: {name}")
            continue
        alt = im["alt"].strip()
        if not alt or re.search(r"\.(png|svg|jpe?g|gif)$|jupyter_execute|_images/", alt, re.IGNORECASE):
            bad.append(f"image without real alt text: {name}")
        if not src.startswith("file://") or im["shown"] < 100:
            continue  # icons of the theme; figures are wider
        path = Path(urllib.parse.unquote(urllib.parse.urlsplit(src).path))
        if path.suffix.lower() == ".svg":
            bad += _svg_problems(path, im, name, width)
        elif path.suffix.lower() in (".png", ".jpg", ".jpeg"):
            bad += _png_problems(path, im, name, width)
    return bad


def _svg_problems(path, im, name, width):
    """An SVG figure's text as paths, or too small on screen."""
    res = _svg_min_text(path)
    if res is None:
        return []
    smallest, vbw, _ntext, glyph_paths, tiniest = res
    if glyph_paths:
        return [f"SVG figure {name} has its text as paths: set svg.fonttype = 'none' (bookstyle.use())"]
    if smallest and vbw:
        px = smallest * im["shown"] / vbw
        if px < MIN_FIGURE_TEXT_PX - 1e-6:
            return [f"figure text {px:.1f} px on screen at {width} px (< {MIN_FIGURE_TEXT_PX:g}): "
                    f"{name} ({smallest:g} units in a {vbw:g}-unit-wide SVG shown "
                    f"{im['shown']:.0f} px wide)"]
        if width < 600 and tiniest:
            px = tiniest * im["shown"] / vbw
            if px < MIN_PHONE_TEXT_PX - 1e-6:
                return [f"figure text (sub- or superscript) {px:.1f} px on screen at {width} px "
                        f"(< {MIN_PHONE_TEXT_PX:g}): {name} ({tiniest:g} units in a {vbw:g}-unit-wide SVG "
                        f"shown {im['shown']:.0f} px wide)"]
    return []


def _png_problems(path, im, name, width):
    """A raster figure's text too small on screen (at its dpi), or not sharp on HiDPI screens."""
    bad = []
    ratio = im["shown"] / im["natural"]
    dpi = 100.0
    try:
        from PIL import Image

        with Image.open(path) as pil:
            dpi = float((pil.info.get("dpi") or (100.0,))[0]) or 100.0
    except (ImportError, OSError, ValueError, TypeError):
        dpi = 100.0  # no PIL or an odd file: assume matplotlib's 100 dpi
    px = PNG_ASSUMED_PT * dpi / 72 * ratio
    if px < MIN_FIGURE_TEXT_PX:
        bad.append(f"figure text ~{px:.1f} px on screen at {width} px (< {MIN_FIGURE_TEXT_PX:g}): {name} "
                   f"is {im['natural']} px at {dpi:g} dpi shown {im['shown']:.0f} px wide (use SVG)")
    if width == WIDTHS[0] and ratio > 0.55:
        bad.append(f"PNG {name} is not sharp on HiDPI screens ({im['natural']} px shown "
                   f"{im['shown']:.0f} px wide; use SVG or a 2x PNG)")
    return bad


def _browser_problems(info, events, width):
    wide_screen = width == WIDTHS[0]
    bad = _math_problems(info, wide_screen) + _pre_problems(info, wide_screen)
    for s in info["openSolutionOutputs"]:
        bad.append(f"solution output visible without opening the dropdown: {s!r}")
    bad += _image_problems(info["images"], width)
    bad += _layout_problems(info, wide_screen, width)
    bad += _event_problems(events)
    return bad


def _math_problems(info, wide_screen):
    """MathJax that typeset nothing or failed, raw TeX, equations that overlap or do not fit."""
    bad = []
    if info["hasMath"] and info["typeset"] == 0:
        bad.append("has math but MathJax typeset nothing")
    if info["mathErrors"]:
        bad.append(f"{info['mathErrors']} MathJax error node(s)")
    if info["raw"]:
        bad.append(f"raw TeX delimiters left in the text: {info['raw']}")
    for m in info["math"]:
        if m["overlap"]:
            bad.append(f"equation number overlaps its equation: {m['text']!r}")
        if m["outOfParent"] > 1:
            bad.append(f"display equation cut off by its container ({m['outOfParent']:.0f} px): {m['text']!r}")
        if m["over"] > 1:
            if wide_screen:
                bad.append(f"display equation wider than the column ({m['need']} > {m['width']} px): "
                           f"break it with aligned/split: {m['text']!r}")
            elif not (m["scrolls"] and m["cue"]):
                bad.append(f"display equation clipped with no scroll cue ({m['need']} > {m['width']} px): "
                           f"{m['text']!r}")
            elif not m["bar"]:
                bad.append(f"display equation scrolls without a visible scrollbar (book.js/book.css) "
                           f"({m['need']} > {m['width']} px): {m['text']!r}")
    if not wide_screen:
        bad += _inline_math_problems(info)
    return bad


def _inline_math_problems(info):
    """Inline formulas wider than the text column (at 390 px), or scrolling without the cue and the bar."""
    bad = []
    for f in info["inline"]:
        where = f"${f['tex']}$ in #{f['section']} ({f['where']!r})"
        if not f.get("fits", False):
            bad.append(f"inline formula wider than the text column ({f['width']} > {f['room']} px; break it, "
                       f"display it or let book.js make it scroll): {where}")
        elif not (f["scrolls"] and f["cue"]):
            bad.append(f"inline formula cut off with no scroll cue ({f['over']} px hidden): {where}")
        elif not f["bar"]:
            bad.append(f"inline formula scrolls without a visible scrollbar (book.js/book.css): {where}")
    return bad


def _pre_problems(info, wide_screen):
    """Code and output blocks wider than their box (on a phone: without a scroll cue)."""
    bad = []
    for p in info["pres"]:
        if p["over"] > 1:
            if wide_screen:
                bad.append(f"{p['where']} line wider than its box ({p['need']} > {p['width']} px): {p['text']!r}")
            elif not (p["scrolls"] and p["cue"]):
                bad.append(f"{p['where']} block cut off with no scroll cue: {p['text']!r}")
            elif not p["bar"]:
                bad.append(f"{p['where']} block scrolls without a visible scrollbar (book.js/book.css): "
                           f"{p['text']!r}")
    return bad


def _layout_problems(info, wide_screen, width=None):
    """Sideways scrolling, wide tables, extra search boxes, a dark mode."""
    bad = []
    # a phone widens its layout viewport (innerWidth) to a page that is too wide, and zooms out:
    # compare with the device's width, not innerWidth
    view = min(info["viewWidth"], width or info["viewWidth"])
    if info["pageWidth"] > view + 1:
        bad.append(f"page scrolls sideways (or a phone zooms it out): {info['pageWidth']} px wide in a "
                   f"{view} px window")
    if wide_screen:
        for t in info["wide"]:
            bad.append(f"table wider than its column ({t['table']} > {t['column']} px): {t['text']!r}")
        if info["searchBoxes"] > 1 and not info["isSearchPage"]:
            bad.append(f"{info['searchBoxes']} visible search boxes, expected one")
    if info["toggles"]:
        bad.append("the dark-mode switch is visible (the book is light only: book.css)")
    if info["theme"] not in ("", "light"):
        bad.append(f"page is in {info['theme']!r} mode (the book is light only)")
    return bad


def _event_problems(events):
    """Script and console errors, and requests that leave file://."""
    bad = []
    for ev in events:
        method, params = ev.get("method"), ev.get("params", {})
        if method == "Runtime.exceptionThrown":
            d = params.get("exceptionDetails", {})
            bad.append(f"script error: {d.get('exception', {}).get('description') or d.get('text')}")
        elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            bad.append(f"console error: {[a.get('value', a.get('description')) for a in params.get('args', [])]}")
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            e = params["entry"]
            bad.append(f"console error: {e.get('text')} ({e.get('url', '')})")
        elif method == "Network.requestWillBeSent":
            url = params.get("request", {}).get("url", "")
            if not url.startswith(("file://", "data:", "blob:", "about:")):
                bad.append(f"request leaves file://: {url}")
    return bad


@pytest.mark.parametrize("name", PAGES)
@pytest.mark.parametrize("width", WIDTHS)
def test_browser(browser, width, name):
    page = _page(name)
    if _REDIRECT.match(page.read_text(encoding="utf-8", errors="replace")[:300]):
        pytest.skip("a redirect page (test_static checks its target)")
    info, events = _load(browser, page, width)
    bad = _browser_problems(info, events, width)
    # the same message twice (e.g. one console error per script) says nothing new
    bad = list(dict.fromkeys(bad))
    assert not bad, f"{name} at {width} px: {len(bad)} problem(s):\n  " + "\n  ".join(bad)


def test_chapters_with_math_are_typeset(browser):
    # A check of the check: the chapters do have math, and it was typeset.
    page = HTML / "book" / "gradient.html"
    if not page.is_file():
        _unavailable("the gradient chapter was not built")
    info, _ = _load(browser, page, WIDTHS[0])
    assert info["hasMath"] and info["typeset"] > 10


# Words whose search results have excerpts with math in them (a page's TeX is
# still TeX in the HTML that Sphinx's search cuts the excerpt from).
SEARCH_QUERIES = ("states", "Hessian", "dimension")

_SEARCH = r"""
(async () => {
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  const t0 = Date.now();
  let n = -1, stable = 0;
  // wait until the result list and its excerpts stop growing
  while (Date.now() - t0 < 45000 && stable < 6) {
    await sleep(250);
    const k = document.querySelectorAll('#search-results li, #search-results p.context').length;
    stable = (k === n && k > 0) ? stable + 1 : 0;
    n = k;
  }
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) await MathJax.startup.promise;
  await sleep(1500);
  const ctx = [...document.querySelectorAll('#search-results p.context')];
  const raw = ctx.map(p => { const c = p.cloneNode(true);
    c.querySelectorAll('mjx-container').forEach(e => e.remove()); return c.textContent; })
    .filter(t => /\\[()\[\]]|\\(frac|begin|mathbb|mathrm|top|sqrt)\b/.test(t)).map(t => t.slice(0, 160));
  return {results: document.querySelectorAll('#search-results li').length, excerpts: ctx.length,
          typeset: document.querySelectorAll('#search-results mjx-container').length, raw};
})()
"""


def test_search_excerpts_show_no_raw_tex(browser):
    """Search results (served over http, as Sphinx's search fetches each page for its excerpt)."""
    import functools
    import http.server
    import threading

    if not (HTML / "search.html").is_file():
        _unavailable(f"{HTML / 'search.html'} is missing: run `make book` first")
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(HTML))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    bad, total = [], 0
    try:
        for q in SEARCH_QUERIES:
            target = browser.call("Target.createTarget", url="about:blank")["targetId"]
            session = browser.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            try:
                browser.call("Page.enable", session)
                browser.call("Page.navigate", session,
                             url=f"http://127.0.0.1:{server.server_port}/search.html?q={urllib.parse.quote(q)}")
                browser.wait_for("Page.loadEventFired", session)
                res = browser.evaluate(session, _SEARCH)
            finally:
                browser.call("Target.closeTarget", targetId=target)
                browser.events = [e for e in browser.events if e.get("sessionId") != session]
            assert res["results"] > 0, f"searching {q!r} found nothing: {res}"
            total += res["excerpts"]
            bad += [f"{q!r}: {t!r}" for t in res["raw"]]
    finally:
        server.shutdown()
        server.server_close()
    assert total > 0, "no search result had an excerpt"
    assert not bad, f"{len(bad)} search excerpt(s) show raw TeX:\n  " + "\n  ".join(bad[:20])
