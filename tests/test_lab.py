"""The notebooks as a reader runs them: JupyterLab (``make lab``) in headless Chromium (issue 28).

For each chapter, a JupyterLab server started here (127.0.0.1, a free port, a
random token, its own config, runtime and settings folders) opens the
notebook, runs all cells, and the test reads the page as a reader sees it,
through JupyterLab's own model and the rendered cells:

* no cell raised (an ``error`` output), and every code cell ran;
* no raw MyST left in a rendered Markdown cell: a role (``{eq}`...```,
  ``{glue:text}`...```), a directive fence or option line (`````{``,
  ``:label:``, ``:class:``), a target line ``(name)=``, a ``$``;
* no glue placeholder: jupyterlab-myst renders the roles it does not know
  as an error chip; the numbers of the prose come from ``{eval}`` (which the
  kernel fills in when the Markdown cell is run);
* no visible plumbing: a code cell the page hides (``remove-cell``,
  ``remove-input``, ``hide-input``...) is collapsed
  (``metadata.jupyter.source_hidden``, kept in sync with the book's tags by
  ``book/_ext/sync_hidden.py``), and no open cell glues or sets threads or
  seeds (an ``assert`` in a cell the page shows is part of its teaching code);
* no open solution: a solution's text is a collapsed dropdown, and the code
  cells of a solution are collapsed (their source; JupyterLab 4 shows the
  outputs of every cell it runs, whatever ``outputs_hidden`` says, so a
  ``remove-cell`` cell must also print nothing).

``LQR_LAB_NOTEBOOKS=gauss_newton,hessian`` picks chapters (default: every
``book/*.ipynb``); ``LQR_LAB_ROOT=DIR`` serves another folder of notebooks
(a copy, for trying a conversion); ``LQR_LAB_SCREENSHOTS=DIR`` saves
screenshots of each notebook before and after "Run All" (``LQR_LAB_SCREENSHOT_PAGES``
screens from the top, and one at each cell of ``LQR_LAB_SCREENSHOT_CELLS=3,29``). Without Chromium,
JupyterLab or jupyterlab-myst the test skips locally and FAILS under
``CI=true``. The server, its kernels and the browser are stopped at the end.
"""

from __future__ import annotations

import base64
import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "book" / "_ext"))
from chromium import Chromium, find_chromium  # noqa: E402  (book/_ext is on sys.path only from here)

LAB_ROOT = Path(os.environ.get("LQR_LAB_ROOT") or ROOT / "book").resolve()
IN_CI = os.environ.get("CI", "").lower() == "true"
RUN_TIMEOUT = 900.0   # seconds for one notebook's Run All
WIDTH, HEIGHT = 1280, 1000

_PLUMBING = re.compile(
    r"^\s*(glue\(|assert\b|torch\.set_num_threads|np\.random\.seed|torch\.manual_seed)", re.MULTILINE)
_HIDING_TAGS = {"remove-cell", "hide-cell", "remove-input", "hide-input"}
_RAW_MYST = [
    (re.compile(r"\{[a-z][\w:-]*\}`"), "raw MyST role"),
    (re.compile(r"^\s*(```+|:::+)\s*\{", re.MULTILINE), "raw directive fence"),
    (re.compile(r"^\s*:(label|class|nonumber|pyobject|language|lines|name):", re.MULTILINE),
     "raw directive option"),
    (re.compile(r"^\s*\([\w-]+\)=\s*$", re.MULTILINE), "raw target line `(name)=`"),
    (re.compile(r"\$"), "raw `$` (math not rendered)"),
    (re.compile(r"\\(frac|operatorname|mathrm|top|sqrt|begin)\b"), "raw TeX"),
]


def _unavailable(msg):
    if IN_CI:
        pytest.fail(f"CI=true and {msg}")
    pytest.skip(msg)


def _notebooks():
    wanted = [w.strip().removesuffix(".ipynb") for w in os.environ.get("LQR_LAB_NOTEBOOKS", "").split(",")
              if w.strip()]
    found = sorted(p.stem for p in LAB_ROOT.glob("*.ipynb"))
    return [n for n in found if not wanted or n in wanted] or ["<no notebook>"]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _jupyter():
    exe = Path(sys.executable).with_name("jupyter")
    return str(exe) if exe.exists() else shutil.which("jupyter")


@pytest.fixture(scope="module")
def lab():
    """(base URL, token) of a JupyterLab server on 127.0.0.1 serving LAB_ROOT; stopped afterwards."""
    try:
        import jupyterlab  # noqa: F401
        import jupyterlab_myst  # noqa: F401
        import websocket  # noqa: F401
    except ImportError as e:
        _unavailable(f"{e.name} is not installed (requirements.txt pins it)")
    if find_chromium() is None:
        _unavailable("no Chromium on this machine (Debian: apt-get install chromium); .ci/run installs it")
    port, token = _free_port(), secrets.token_hex(16)
    tmp = Path(tempfile.mkdtemp(prefix="lqr-lab-"))
    settings = tmp / "settings"
    # no news popup, no update check, every cell in the DOM (no virtual scrolling)
    for name, value in {"@jupyterlab/apputils-extension/notification": {"fetchNews": "false",
                                                                        "checkForUpdates": False},
                        "@jupyterlab/notebook-extension/tracker": {"windowingMode": "none"}}.items():
        path = settings / f"{name}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(value), encoding="utf-8")
    env = dict(os.environ, JUPYTER_CONFIG_DIR=str(tmp / "config"), JUPYTER_RUNTIME_DIR=str(tmp / "runtime"),
               JUPYTERLAB_SETTINGS_DIR=str(settings), JUPYTERLAB_WORKSPACES_DIR=str(tmp / "workspaces"),
               OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    env.pop("MPLBACKEND", None)
    args = [_jupyter(), "lab", "--no-browser", "--ip=127.0.0.1", f"--port={port}", "--port-retries=0",
            f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={LAB_ROOT}",
            "--LabApp.expose_app_in_browser=True", "--ServerApp.open_browser=False"]
    if hasattr(os, "getuid") and os.getuid() == 0:
        args.append("--allow-root")
    log = open(tmp / "server.log", "w")
    proc = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2)
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(f"JupyterLab did not start: {(tmp / 'server.log').read_text()[-2000:]}")
                time.sleep(0.3)
        yield base, token
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture(scope="module")
def browser(lab):
    with Chromium(width=WIDTH, height=HEIGHT, timeout=120) as dt:
        yield dt


_OPEN = r"""
(async () => {
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  const t0 = Date.now();
  let nb = null;
  while (Date.now() - t0 < 120000) {
    nb = window.jupyterapp && jupyterapp.shell.currentWidget;
    if (nb && nb.content && nb.content.widgets && nb.content.widgets.length && nb.sessionContext &&
        nb.sessionContext.session && nb.sessionContext.session.kernel) break;
    await sleep(200);
  }
  if (!nb || !nb.content) return {ok: false, why: 'no notebook widget'};
  await nb.sessionContext.ready;
  // render every Markdown cell (the first one opens in edit mode), leave edit mode
  await jupyterapp.commands.execute('notebook:enter-command-mode');
  for (const w of nb.content.widgets) if (w.model.type === 'markdown') w.rendered = true;
  await sleep(1500);
  return {ok: true, cells: nb.content.widgets.length};
})()
"""

_RUN_ALL = r"""
(async () => {
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  const nb = jupyterapp.shell.currentWidget;
  const kernel = () => nb.sessionContext.session.kernel;
  const t0 = Date.now();
  const done = jupyterapp.commands.execute('notebook:run-all-cells');
  let finished = false;
  done.then(() => { finished = true; }, () => { finished = true; });
  while (Date.now() - t0 < TIMEOUT_MS) {
    await sleep(500);
    if (finished && kernel().status === 'idle') break;
  }
  // markdown cells that were run evaluated their {eval} expressions; give them a moment
  await sleep(2000);
  for (const w of nb.content.widgets) if (w.model.type === 'markdown') w.rendered = true;
  await sleep(1000);
  return {finished, ms: Date.now() - t0, status: kernel().status};
})()
"""

_INSPECT = r"""
(() => {
  const nb = jupyterapp.shell.currentWidget;
  const visible = e => { if (!e) return false; const b = e.getBoundingClientRect();
    return b.width > 0 && b.height > 0 && !e.closest('details:not([open])') &&
      (!e.checkVisibility || e.checkVisibility({visibilityProperty: true})); };
  const cells = nb.content.widgets.map((w, i) => {
    const m = w.model;
    const source = m.sharedModel.getSource();
    const out = {i, type: m.type, source: source.slice(0, 4000), inputHidden: !!w.inputHidden,
                 outputHidden: !!w.outputHidden};
    if (m.type === 'code') {
      out.executionCount = m.executionCount;
      const outputs = m.outputs.toJSON();
      out.errors = outputs.filter(o => o.output_type === 'error')
        .map(o => `${o.ename}: ${o.evalue}`.slice(0, 300));
      out.stderr = outputs.filter(o => o.output_type === 'stream' && o.name === 'stderr')
        .map(o => [].concat(o.text).join('').slice(0, 300));
      // what a reader sees under the cell (glue's own display_data has no renderable mime type)
      const renders = o => Object.keys(o.data || {}).some(k => !k.startsWith('application/papermill'));
      out.shown = outputs.filter(o => o.output_type === 'stream' || o.output_type === 'execute_result' ||
                                      (o.output_type === 'display_data' && renders(o)))
        .map(o => ([].concat(o.text || (o.data && o.data['text/plain']) || '').join('') || o.output_type).slice(0, 80));
      out.tags = (m.getMetadata && m.getMetadata('tags')) || [];
    } else if (m.type === 'markdown') {
      const r = w.node.querySelector('.jp-MarkdownOutput, .jp-RenderedMarkdown, .myst');
      let text = '', errors = [], openSolutions = 0, solutions = 0;
      if (r) {
        const clone = r.cloneNode(true);
        clone.querySelectorAll('.katex, .katex-display, mjx-container, math, pre, code, script, style')
          .forEach(e => e.remove());
        text = clone.innerText || clone.textContent || '';
        errors = [...r.querySelectorAll('[class*="error"], .myst-error, [data-error]')]
          .map(e => (e.textContent || '').trim().slice(0, 120)).filter(Boolean);
        const sols = [...r.querySelectorAll('[class*="solution"], details')]
          .filter(e => /solution/i.test(e.textContent.slice(0, 200)));
        solutions = sols.length;
        openSolutions = sols.filter(e => (e.tagName === 'DETAILS' ? e.open : true) &&
          ![...e.querySelectorAll('details')].some(d => !d.open)).length;
      }
      Object.assign(out, {rendered: !!w.rendered, text: text.slice(0, 6000), errors, solutions, openSolutions});
    }
    return out;
  });
  return {cells, kernel: nb.sessionContext.session.kernel.status};
})()
"""


def _markdown_problems(c, where):
    bad = []
    text = c.get("text", "")
    if not c.get("rendered"):
        bad.append(f"{where}: Markdown cell not rendered")
    for pat, what in _RAW_MYST:
        m = pat.search(text)
        if m:
            bad.append(f"{where}: {what}: ...{text[max(0, m.start() - 40):m.end() + 40].strip()!r}...")
    glue = re.search(r"\{glue(:[a-z]+)?\}`[^`]*`", c["source"])
    if glue:
        bad.append(f"{where}: a glue placeholder (JupyterLab has no glue: use {{eval}}, "
                   f"book/_ext/glue_to_eval.py): {glue.group(0)!r}")
    for e in c.get("errors", [])[:3]:
        bad.append(f"{where}: jupyterlab-myst error: {e!r}")
    if c.get("openSolutions"):
        bad.append(f"{where}: solution shown open (give it `:class: dropdown`)")
    return bad


def _code_problems(c, where, in_solution):
    bad = [f"{where}: raised {e}" for e in c.get("errors", [])]
    if c.get("executionCount") is None:
        bad.append(f"{where}: did not run")
    # plumbing: a cell the page hides (a hiding tag) that JupyterLab shows open, or any open cell
    # that glues or seeds; an assert in a cell the page shows is part of the teaching code
    hidden_on_page = bool(set(c.get("tags", [])) & _HIDING_TAGS)
    plumbing = _PLUMBING.search(c["source"])
    if not c["inputHidden"] and not in_solution and (hidden_on_page or (plumbing and not
                                                                         plumbing.group(0).strip() == "assert")):
        what = plumbing.group(0).strip() if plumbing else "a cell the page hides"
        bad.append(f"{where}: visible plumbing `{what}` (collapse it: python book/_ext/sync_hidden.py)")
    if in_solution and not c["inputHidden"]:
        bad.append(f"{where}: a solution's code cell is open (python book/_ext/sync_hidden.py)")
    # JupyterLab shows the outputs of every cell it runs (CodeCell.execute sets
    # outputHidden = false), so a cell the book removes must print nothing
    if "remove-cell" in c.get("tags", []) and c.get("shown"):
        bad.append(f"{where}: a hidden (remove-cell) cell prints {c['shown'][0]!r}: JupyterLab shows it "
                   "after Run All (make it silent)")
    return bad


def _lab_problems(info):
    bad = []
    in_solution = False
    for c in info["cells"]:
        head = (c["source"].strip().splitlines() or [""])[0][:60]
        where = f"cell {c['i']} ({head!r})"
        if c["type"] == "markdown":
            if "{solution-start}" in c["source"]:
                in_solution = True
            if "{solution-end}" in c["source"]:
                in_solution = False
            bad += _markdown_problems(c, where)
        elif c["type"] == "code":
            bad += _code_problems(c, where, in_solution)
    return bad


# the current notebook's scroll box: the first ancestor of its first cell that scrolls
_SCROLLER = ("(() => { let e = jupyterapp.shell.currentWidget.content.widgets[0].node;"
             " while (e && !(['auto', 'scroll'].includes(getComputedStyle(e).overflowY)"
             " && e.scrollHeight > e.clientHeight)) e = e.parentElement; return e; })()")


def _shot(dt, session, name, when):
    shots = os.environ.get("LQR_LAB_SCREENSHOTS")
    if not shots:
        return
    out = Path(shots)
    out.mkdir(parents=True, exist_ok=True)
    dt.evaluate(session, f"(async () => {{ const s = {_SCROLLER}; if (s) s.scrollTop = 0;"
                         " await new Promise(r => setTimeout(r, 800)); })()")
    for i in [int(x) for x in os.environ.get("LQR_LAB_SCREENSHOT_CELLS", "").split(",") if x.strip()]:
        dt.evaluate(session, f"(async () => {{ const w = jupyterapp.shell.currentWidget.content.widgets[{i}];"
                             f" if (w) w.node.scrollIntoView(); await new Promise(r => setTimeout(r, 800)); }})()")
        png = dt.call("Page.captureScreenshot", session, format="png")
        (out / f"{name}-{when}-cell{i}.png").write_bytes(base64.b64decode(png["data"]))
    for k in range(int(os.environ.get("LQR_LAB_SCREENSHOT_PAGES", "3"))):
        png = dt.call("Page.captureScreenshot", session, format="png")
        (out / f"{name}-{when}-{k}.png").write_bytes(base64.b64decode(png["data"]))
        dt.evaluate(session, f"(async () => {{ const s = {_SCROLLER};"
                             f" if (s) s.scrollTop += {HEIGHT - 150};"
                             f" await new Promise(r => setTimeout(r, 800)); }})()")


@pytest.mark.parametrize("name", _notebooks())
def test_lab(lab, browser, name):
    if name == "<no notebook>":
        _unavailable(f"no notebook under {LAB_ROOT} (or LQR_LAB_NOTEBOOKS matched none)")
    base, token = lab
    dt = browser
    # a workspace of its own, reset: only this notebook opens (no tab of an earlier test restored)
    url = f"{base}/lab/workspaces/lqr-{name}/tree/{name}.ipynb?reset&token={token}"
    session, target = dt.open_page(url, width=WIDTH, height=HEIGHT)
    try:
        opened = dt.evaluate(session, _OPEN, timeout=180)
        assert opened["ok"], f"{name}: JupyterLab did not open the notebook: {opened}"
        _shot(dt, session, name, "open")
        ran = dt.evaluate(session, _RUN_ALL.replace("TIMEOUT_MS", str(int(RUN_TIMEOUT * 1000))),
                          timeout=RUN_TIMEOUT + 60)
        info = dt.evaluate(session, _INSPECT, timeout=120)
        _shot(dt, session, name, "run")
        bad = [] if ran["finished"] else [f"Run All did not finish in {RUN_TIMEOUT:.0f} s"]
        bad += _lab_problems(info)
        # shut the kernel down (the server stops the rest at the end)
        dt.evaluate(session, "jupyterapp.shell.currentWidget.sessionContext.shutdown().then(() => 1)",
                    timeout=60)
    finally:
        dt.close_page(target, session)
    bad = list(dict.fromkeys(bad))
    assert not bad, f"{name} in JupyterLab: {len(bad)} problem(s):\n  " + "\n  ".join(bad[:200])
