"""The built book, checked as a reader sees it: every page in headless Chromium.

Run after ``make book`` (``make check-html`` does both). For every page of
``_build/html`` the test loads the page at 1280 x 900 px through the Chrome
DevTools protocol and checks that

* MathJax typeset every formula: pages whose source has math have typeset
  nodes, no raw ``$$``, ``\\(`` or ``\\[`` is left in the text, and there is
  no MathJax error node;
* every image loaded and has alt text that is not a file name;
* nothing was logged to the console as an error and no script threw;
* no request left ``file://`` (the book must render offline);
* the page fits its width: no horizontal scrolling of the whole page, and no
  table wider than the column that holds it;
* every internal link points to an existing file, and every ``#anchor`` to
  an element of that page.

It skips, saying why, when no Chromium is installed or the book is not built;
``.ci/run`` installs Debian's ``chromium`` first, so in CI it runs. Set
``LQR_HTML_SCREENSHOTS=DIR`` to also save a PNG of every page.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.parse
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HTML = ROOT / "_build" / "html"
WIDTH, HEIGHT = 1280, 900
PAGE_TIMEOUT = 60.0

websocket = pytest.importorskip("websocket", reason="websocket-client is needed to drive Chromium")


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _pages():
    if not (HTML / "index.html").is_file():
        return []
    skip = {"_static", "_sources", "_images"}
    return sorted(p for p in HTML.rglob("*.html") if not skip.intersection(p.relative_to(HTML).parts))


class DevTools:
    """A minimal Chrome DevTools protocol client over one websocket (flat sessions)."""

    def __init__(self, url):
        self.ws = websocket.create_connection(url, timeout=PAGE_TIMEOUT, suppress_origin=True)
        self.next_id = 0
        self.events = []

    def call(self, method, session=None, **params):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for(self, method, session, timeout=PAGE_TIMEOUT):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for ev in self.events:
                if ev.get("method") == method and ev.get("sessionId") == session:
                    return ev
            self.ws.settimeout(max(0.1, deadline - time.monotonic()))
            try:
                self.events.append(json.loads(self.ws.recv()))
            except websocket.WebSocketTimeoutException:
                break
        raise TimeoutError(f"no {method} within {timeout} s")

    def evaluate(self, session, expression):
        res = self.call("Runtime.evaluate", session, expression=expression, awaitPromise=True,
                        returnByValue=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"page script failed: {res['exceptionDetails']}")
        return res["result"].get("value")

    def close(self):
        self.ws.close()


@pytest.fixture(scope="module")
def browser():
    exe = _chromium()
    if exe is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium); .ci/run installs it")
    if not _pages():
        pytest.skip(f"the book is not built ({HTML / 'index.html'} is missing): run `make book` first")
    profile = tempfile.mkdtemp(prefix="lqr-chromium-")
    # The flags keep Chromium off the network (this machine has none) and
    # out of first-run work; --remote-debugging-port=0 picks a free port and
    # writes it to DevToolsActivePort in the profile.
    proc = subprocess.Popen(
        [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--hide-scrollbars", "--allow-file-access-from-files",
         f"--window-size={WIDTH},{HEIGHT}", "--remote-debugging-port=0", "--remote-allow-origins=*",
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
    dt = DevTools(f"ws://127.0.0.1:{port}{path}")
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
  // MathJax 3 loads deferred; wait for it to exist, then for its typesetting.
  const hasMath = document.querySelector('.math') !== null;
  while (hasMath && !(window.MathJax && MathJax.startup && MathJax.startup.promise) && Date.now() - t0 < 20000)
    await new Promise(r => setTimeout(r, 50));
  if (hasMath && window.MathJax && MathJax.startup) await MathJax.startup.promise;
  const imgs = [...document.images];
  await Promise.all(imgs.map(i => i.complete ? null : new Promise(r => { i.onload = i.onerror = r; })));
  const main = document.querySelector('main') || document.body || document.documentElement;
  const clone = main.cloneNode(true);
  clone.querySelectorAll('pre, code, script, style, mjx-container, .highlight').forEach(e => e.remove());
  const text = clone.textContent;
  const raw = [];
  for (const pat of ['$$', '\\(', '\\[']) if (text.includes(pat)) raw.push(pat);
  const wide = [];
  main.querySelectorAll('table').forEach(t => {
    const box = t.parentElement;
    if (t.scrollWidth > box.clientWidth + 2)
      wide.push({text: (t.innerText || '').slice(0, 60), table: t.scrollWidth, column: box.clientWidth});
  });
  const searchBoxes = [...document.querySelectorAll('input[type=search], .search-button, .search-button-field')]
    .filter(e => e.offsetParent !== null && e.getBoundingClientRect().width > 0).length;
  return {
    hasMath,
    isSearchPage: location.pathname.endsWith('/search.html'),
    typeset: document.querySelectorAll('mjx-container').length,
    mathErrors: document.querySelectorAll('mjx-merror, [data-mjx-error]').length,
    raw,
    brokenImages: imgs.filter(i => !(i.naturalWidth > 0)).map(i => i.getAttribute('src')),
    // a figure's alt text must say what it shows, not repeat the file name
    badAlt: imgs.filter(i => !(i.alt || '').trim() || /\.(png|svg|jpe?g|gif)$|jupyter_execute|_images\//i.test(i.alt))
                .map(i => i.getAttribute('src')),
    pageWidth: document.documentElement.scrollWidth,
    viewWidth: window.innerWidth,
    wide,
    searchBoxes,
    links: [...document.querySelectorAll('a[href]')].map(a => a.href),
    ids: [...document.querySelectorAll('[id]')].map(e => e.id)
         .concat([...document.querySelectorAll('a[name]')].map(a => a.name)),
  };
})()
"""


def _load(dt, page):
    target = dt.call("Target.createTarget", url="about:blank")["targetId"]
    session = dt.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
    for domain in ("Page", "Runtime", "Log", "Network"):
        dt.call(f"{domain}.enable", session)
    dt.call("Emulation.setDeviceMetricsOverride", session, width=WIDTH, height=HEIGHT,
            deviceScaleFactor=1, mobile=False)
    dt.events = [e for e in dt.events if e.get("sessionId") != session]
    dt.call("Page.navigate", session, url=page.as_uri())
    dt.wait_for("Page.loadEventFired", session)
    info = dt.evaluate(session, _INSPECT)
    shots = os.environ.get("LQR_HTML_SCREENSHOTS")
    if shots:
        out = Path(shots) / (str(page.relative_to(HTML)).replace(os.sep, "__") + ".png")
        out.parent.mkdir(parents=True, exist_ok=True)
        png = dt.call("Page.captureScreenshot", session, format="png", captureBeyondViewport=False)
        out.write_bytes(base64.b64decode(png["data"]))
    events = [e for e in dt.events if e.get("sessionId") == session]
    dt.call("Target.closeTarget", targetId=target)
    return info, events


def _problems(info, events):
    bad = []
    if info["hasMath"] and info["typeset"] == 0:
        bad.append("has math but MathJax typeset nothing")
    if info["mathErrors"]:
        bad.append(f"{info['mathErrors']} MathJax error node(s)")
    if info["raw"]:
        bad.append(f"raw TeX delimiters left in the text: {info['raw']}")
    if info["brokenImages"]:
        bad.append(f"images that did not load: {info['brokenImages']}")
    if info["badAlt"]:
        bad.append(f"images whose alt text is empty or a file name: {info['badAlt']}")
    if info["pageWidth"] > info["viewWidth"] + 1:
        bad.append(f"page scrolls sideways: {info['pageWidth']} px wide in a {info['viewWidth']} px window")
    for t in info["wide"]:
        bad.append(f"table wider than its column ({t['table']} > {t['column']} px): {t['text']!r}")
    if info["searchBoxes"] > 1 and not info.get("isSearchPage"):
        bad.append(f"{info['searchBoxes']} visible search boxes, expected one")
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


def _ids_of(path, cache):
    if path not in cache:
        text = path.read_text(encoding="utf-8", errors="replace")
        cache[path] = set(re.findall(r'\b(?:id|name)="([^"]+)"', text))
    return cache[path]


_REDIRECT = re.compile(r'^\s*<meta http-equiv="Refresh" content="0; url=([^"]+)"', re.I)


def test_every_page_renders_offline_and_fits(browser):
    pages = _pages()
    problems, ids, links = {}, {}, {}
    for page in pages:
        redirect = _REDIRECT.match(page.read_text(encoding="utf-8", errors="replace")[:300])
        if redirect:  # the root index.html only forwards to the first page
            if not (page.parent / redirect.group(1)).is_file():
                problems[str(page.relative_to(HTML))] = [f"redirects to a missing page: {redirect.group(1)}"]
            continue
        info, events = _load(browser, page)
        ids[page] = set(info["ids"])
        links[page] = info["links"]
        bad = _problems(info, events)
        if bad:
            problems[str(page.relative_to(HTML))] = bad
    # internal links and anchors
    for page, hrefs in links.items():
        for href in hrefs:
            url = urllib.parse.urlsplit(href)
            if url.scheme != "file":
                continue  # external links are fine to show; nothing is fetched
            target = Path(urllib.parse.unquote(url.path))
            if target.is_dir():
                target = target / "index.html"
            where = str(page.relative_to(HTML))
            if not target.exists():
                problems.setdefault(where, []).append(f"link to a missing file: {href}")
                continue
            frag = urllib.parse.unquote(url.fragment)
            if frag and target.suffix == ".html":
                known = ids.get(target) if target in ids else _ids_of(target, ids)
                if frag not in known:
                    problems.setdefault(where, []).append(f"link to a missing anchor: {href}")
    report = "\n".join(f"{p}:\n  " + "\n  ".join(sorted(set(b))) for p, b in sorted(problems.items()))
    assert not problems, f"{len(problems)} of {len(pages)} pages have problems:\n{report}"


def test_every_chapter_with_math_is_typeset(browser):
    # A check of the check: the chapters do have math, and it was typeset.
    page = HTML / "book" / "gradient.html"
    if not page.is_file():
        pytest.skip("the gradient chapter was not built")
    info, _ = _load(browser, page)
    assert info["hasMath"] and info["typeset"] > 10
