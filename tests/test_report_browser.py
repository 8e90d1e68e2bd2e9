"""Reports opened in a real browser: headless Chromium driven over the DevTools protocol.

The browser is started with ``--remote-debugging-pipe`` (the protocol's JSON messages on file
descriptors 3 and 4, each ended by a NUL byte), so no websocket client is needed. For each
generated report the test asserts that the page loads with no console error, no uncaught
exception and no failed or network request, that every figure element has rendered with a
non-zero size, and that a screenshot of the page is not blank.
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np
import pytest

import quadid as qi
from quadid.report import Section
from test_report import demo_dir  # noqa: F401  (one demo run shared with test_report.py)

CHROMIUM = next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium binary found (Debian package 'chromium')")
# Generous: a loaded 2-core CI machine can take tens of seconds to lay out and capture a long page;
# a hang still ends the test.
TIMEOUT_S = 120.0


class Browser:
    """A headless Chromium with one page, spoken to over the DevTools pipe."""

    def __init__(self, profile: Path) -> None:
        r_cmd, w_cmd = os.pipe()  # we write commands -> browser reads fd 3
        r_ev, w_ev = os.pipe()  # browser writes fd 4 -> we read
        args = [
            CHROMIUM,
            "--headless=new",
            "--remote-debugging-pipe",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--window-size=1200,900",
            f"--user-data-dir={profile}",
            "about:blank",
        ]

        def fds() -> None:
            # Move both ends above 4 first, so that placing one on 3 or 4 cannot overwrite the other.
            hi_r, hi_w = fcntl.fcntl(r_cmd, fcntl.F_DUPFD, 10), fcntl.fcntl(w_ev, fcntl.F_DUPFD, 10)
            os.dup2(hi_r, 3)
            os.dup2(hi_w, 4)

        self.proc = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=fds, close_fds=False
        )
        os.close(r_cmd)
        os.close(w_ev)
        self.w, self.r = w_cmd, r_ev
        self.buf = b""
        self.next_id = 0
        self.events: List[Dict[str, Any]] = []
        self.session: Optional[str] = None

    def _read_message(self, deadline: float) -> Dict[str, Any]:
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no answer from Chromium")
            ready, _, _ = select.select([self.r], [], [], left)
            if ready:
                chunk = os.read(self.r, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed the DevTools pipe")
                self.buf += chunk
        msg, self.buf = self.buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method: str, params: Optional[Dict[str, Any]] = None, session: bool = True) -> Dict[str, Any]:
        self.next_id += 1
        msg: Dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        os.write(self.w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            m = self._read_message(deadline)
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def wait_for(self, method: str) -> Dict[str, Any]:
        for e in self.events:
            if e.get("method") == method:
                return e
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            m = self._read_message(deadline)
            self.events.append(m)
            if m.get("method") == method:
                return m

    def open_page(self) -> None:
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True}, session=False)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable")

    def close(self) -> None:
        try:
            self.send("Browser.close", session=False)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self.w, self.r):
            try:
                os.close(fd)
            except OSError:
                pass


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    b = Browser(tmp_path_factory.mktemp("chromium-profile"))
    try:
        b.open_page()
        yield b
    finally:
        b.close()


def load_and_check(b: Browser, path: Path) -> Dict[str, Any]:
    """Opens ``path``; returns the problems seen, the figures' sizes and the screenshot."""
    b.events.clear()
    url = path.resolve().as_uri()
    b.send("Page.navigate", {"url": url})
    b.wait_for("Page.loadEventFired")
    sizes = b.send(
        "Runtime.evaluate",
        {
            "expression": "JSON.stringify([...document.querySelectorAll('figure.qi-figure')].map(f => {"
            "const e = f.querySelector('svg, img'); const r = e ? e.getBoundingClientRect() : {width: 0, height: 0};"
            "return [f.id, r.width, r.height]; }))",
            "returnByValue": True,
        },
    )["result"]["value"]
    height = b.send("Runtime.evaluate", {"expression": "document.documentElement.scrollHeight", "returnByValue": True})
    shot = b.send("Page.captureScreenshot", {"format": "png"})["data"]
    problems = []
    for e in b.events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            problems.append(f"console error: {p.get('args')}")
        elif m == "Runtime.exceptionThrown":
            problems.append(f"exception: {p.get('exceptionDetails', {}).get('text')}")
        elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            problems.append(f"log error: {p['entry'].get('text')}")
        elif m == "Network.loadingFailed":
            problems.append(f"failed request: {p.get('errorText')}")
        elif m == "Network.requestWillBeSent":
            u = p.get("request", {}).get("url", "")
            if not (u == url or u.startswith("data:")):
                problems.append(f"request outside the file: {u}")
    from matplotlib import image

    pixels = image.imread(io.BytesIO(base64.b64decode(shot)), format="png")
    return {"problems": problems, "sizes": json.loads(sizes), "pixels": pixels, "height": height["result"]["value"]}


def assert_renders(b: Browser, path: Path, min_figures: int) -> Dict[str, Any]:
    out = load_and_check(b, path)
    assert out["problems"] == []
    assert len(out["sizes"]) >= min_figures
    for fid, w, h in out["sizes"]:
        assert w > 50 and h > 50, (fid, w, h)
    px = out["pixels"]
    assert px.shape[0] >= 800 and px.shape[1] >= 1000  # the 1200 x 900 window
    rgb = px[..., :3]
    # Not blank: a real share of the pixels differs from the page's white, and there is contrast.
    non_white = float(np.mean(np.any(rgb < 0.9, axis=-1)))
    assert non_white > 0.01, non_white
    assert float(rgb.std()) > 0.05
    return out


def _ident_results():
    rng = np.random.default_rng(3)
    u = np.sign(rng.standard_normal(800))
    y = np.zeros(800)
    for k in range(2, 800):
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.4 * u[k - 1] + 0.05 * rng.standard_normal()
    d = qi.IdData(y, u, 0.01, units={"y": "deg/s", "u0": "us"})
    est, val = d.split(0.6)
    sw = qi.arx_sweep(est, val, na=range(1, 4), nb=range(1, 4), nk=range(1, 3))
    return d, sw, qi.resid(sw.best, val), val


def test_a_report_of_identification_results_renders_in_chromium(browser, tmp_path):
    d, sw, rr, val = _ident_results()
    path = tmp_path / "ident.html"
    qi.report(d, sw, rr, Section(sw.best, data=val, title="chosen model"), path=path, title="identification")
    out = assert_renders(browser, path, min_figures=5)
    assert out["height"] > 900  # several sections below the fold


def test_a_report_of_a_frequency_response_an_anfis_model_and_a_comparison_renders(browser, tmp_path):
    d, sw, rr, val = _ident_results()
    est = d.split(0.6)[0]
    rng = np.random.default_rng(8)
    x = rng.uniform(-1.0, 1.0, (120, 2))
    y = np.sin(2.0 * x[:, 0]) + x[:, 1] ** 2
    net = qi.anfis.fit(x[:90], y[:90], mfs=2, epochs=5, check=(x[90:], y[90:]), seed=2)
    cmp = qi.compare_models([sw.best, qi.armax(est, 2, 1, 1, 1)], {"validation": val, "estimation": est})
    path = tmp_path / "freq.html"
    qi.report(qi.spa(est), net, cmp, path=path, title="frequency response, ANFIS, comparison")
    # Bode (3 panels, one figure), ANFIS membership functions and RMSE history, the comparison bars
    out = assert_renders(browser, path, min_figures=4)
    assert out["height"] > 900


def test_the_demo_report_renders_in_chromium(browser, demo_dir):  # noqa: F811
    path = demo_dir[0] / "report.html"
    assert path.is_file()
    assert_renders(browser, path, min_figures=8)


def test_a_page_with_a_network_request_is_caught(browser, tmp_path):
    # The check itself can fail: a page that fetches an image from the network is reported.
    bad = tmp_path / "bad.html"
    bad.write_text("<html><body><img src='http://127.0.0.1:9/x.png'><script>console.error('boom')</script></body></html>")
    out = load_and_check(browser, bad)
    assert any("console error" in p for p in out["problems"])
    assert any("request" in p for p in out["problems"])
