"""Headless Chromium over the DevTools protocol: the one driver of the book's browser work.

Used by ``book/_ext/print_pdf.py`` (``make pdf``), ``tests/test_html.py`` (the
pages as a reader sees them) and ``tests/test_lab.py`` (the notebooks in
JupyterLab). Needs ``websocket-client`` (a JupyterLab dependency) and a
Chromium on the PATH (Debian: ``apt-get install chromium``).

    with Chromium(width=1280, height=900) as dt:
        session, target = dt.open_page("file:///...")
        value = dt.evaluate(session, "document.title")
        dt.close_page(target)
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

TIMEOUT = 60.0


def find_chromium():
    """Path of a Chromium/Chrome executable, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


class DevTools:
    """A minimal Chrome DevTools protocol client over one websocket (flat sessions)."""

    def __init__(self, url, timeout=TIMEOUT):
        import websocket

        self._ws_mod = websocket
        self.timeout = timeout
        self.ws = websocket.create_connection(url, timeout=timeout, suppress_origin=True)
        self.next_id = 0
        self.events = []

    def call(self, method, session=None, timeout=None, **params):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        self.ws.settimeout(timeout or self.timeout)
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_for(self, method, session, timeout=None):
        timeout = timeout or self.timeout
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for ev in self.events:
                if ev.get("method") == method and ev.get("sessionId") == session:
                    return ev
            self.ws.settimeout(max(0.1, deadline - time.monotonic()))
            try:
                self.events.append(json.loads(self.ws.recv()))
            except self._ws_mod.WebSocketTimeoutException:
                break
        raise TimeoutError(f"no {method} within {timeout} s")

    def evaluate(self, session, expression, timeout=None):
        res = self.call("Runtime.evaluate", session, timeout=timeout, expression=expression,
                        awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"page script failed: {res['exceptionDetails']}")
        return res["result"].get("value")

    def open_page(self, url, width=1280, height=900, domains=("Page", "Runtime", "Log", "Network"),
                  wait_load=True):
        """A new tab at ``url``: (session id, target id). Events of the tab go to ``self.events``."""
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in domains:
            self.call(f"{domain}.enable", session)
        self.call("Emulation.setDeviceMetricsOverride", session, width=width, height=height,
                  deviceScaleFactor=1, mobile=width < 600)
        self.events = [e for e in self.events if e.get("sessionId") != session]
        self.call("Page.navigate", session, url=url)
        if wait_load:
            self.wait_for("Page.loadEventFired", session)
        return session, target

    def page_events(self, session):
        return [e for e in self.events if e.get("sessionId") == session]

    def close_page(self, target, session=None):
        self.call("Target.closeTarget", targetId=target)
        if session:
            self.events = [e for e in self.events if e.get("sessionId") != session]

    def close(self):
        self.ws.close()


class Chromium:
    """Start headless Chromium with a DevTools endpoint; the context value is a ``DevTools``.

    Off the network and out of first-run work; ``--remote-debugging-port=0``
    picks a free port and writes it to DevToolsActivePort in a temporary
    profile, which is removed, with the browser, on exit.
    """

    def __init__(self, exe=None, width=1280, height=900, timeout=TIMEOUT, extra_args=()):
        self.exe = exe or find_chromium()
        if self.exe is None:
            raise FileNotFoundError("no Chromium on this machine (Debian: apt-get install chromium)")
        self.args = [f"--window-size={width},{height}", *extra_args]
        self.timeout = timeout
        self.proc = self.profile = self.dt = None

    def __enter__(self):
        self.profile = tempfile.mkdtemp(prefix="lqr-chromium-")
        self.proc = subprocess.Popen(
            [self.exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--disable-extensions", "--hide-scrollbars", "--allow-file-access-from-files",
             *self.args, "--remote-debugging-port=0", "--remote-allow-origins=*",
             f"--user-data-dir={self.profile}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not port_file.is_file() or len(port_file.read_text().split()) < 2:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self._stop()
                raise RuntimeError(f"Chromium ({self.exe}) did not start its DevTools endpoint")
            time.sleep(0.1)
        port, path = port_file.read_text().split()[:2]
        self.dt = DevTools(f"ws://127.0.0.1:{port}{path}", timeout=self.timeout)
        return self.dt

    def _stop(self):
        if self.dt is not None:
            try:
                self.dt.close()
            except Exception:  # noqa: BLE001  (the browser may be gone already)
                pass
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
        if self.profile:
            shutil.rmtree(self.profile, ignore_errors=True)

    def __exit__(self, *exc):
        self._stop()
        return False
