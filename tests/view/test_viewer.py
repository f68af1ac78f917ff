"""The HTML viewer in headless Chromium (Debian's chromium) through the DevTools protocol: it
loads offline without console errors, has one mesh per module, and renders a non-blank picture.
Without Chromium the browser tests skip (tests/conftest.py ``chromium_path``)."""

import base64
import contextlib
import dataclasses
import html
import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from websockets.sync.client import connect

from reconfig.core import generate
from reconfig.core.task import Plan
from reconfig.view.viewer import html_page, scene_data, write_viewer

#: A task name that ends or keeps open a script element unless the page escapes it.
HOSTILE_NAME = "<!--<script>x</script><b>&amp;"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--remote-debugging-port=0",
         "--window-size=960,640"]


class Page:
    """One Chromium tab driven over the DevTools protocol; collects console errors."""

    def __init__(self, chromium: str, profile: Path):
        self.proc = subprocess.Popen([chromium, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.close()
                raise RuntimeError("chromium did not open its DevTools port")
            time.sleep(0.1)
        port, path = port_file.read_text().split()[:2]
        self.stack = contextlib.ExitStack()
        self.ws = self.stack.enter_context(connect(f"ws://127.0.0.1:{port}{path}", max_size=None, open_timeout=30))
        self.next_id, self.errors, self.requests = 0, [], []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Runtime", "Log", "Page", "Network"):
            self.call(f"{domain}.enable", session=True)

    def call(self, method: str, session: bool = False, timeout: float = 60, **params):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv(timeout=timeout))
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self._event(reply)

    def _event(self, msg) -> None:
        method, params = msg.get("method"), msg.get("params", {})
        if method == "Runtime.consoleAPICalled" and params["type"] in ("error", "assert"):
            self.errors.append(" ".join(str(a.get("value", a.get("description"))) for a in params["args"]))
        elif method == "Runtime.exceptionThrown":
            self.errors.append(params["exceptionDetails"].get("exception", {}).get("description", "exception"))
        elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
            self.errors.append(params["entry"]["text"])
        elif method == "Network.requestWillBeSent":
            self.requests.append(params["request"]["url"])

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", session=True, expression=expression, returnByValue=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 60):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.2)
        raise TimeoutError(expression)

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", session=True, format="png")["data"])

    def close(self) -> None:
        if getattr(self, "stack", None) is not None:
            self.stack.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope="module")
def page(tmp_path_factory, chromium_path):
    p = Page(chromium_path, tmp_path_factory.mktemp("chromium-profile"))
    yield p
    p.close()


@pytest.fixture(scope="module")
def viewer_file(tmp_path_factory):
    entry = generate.scrambled_task(5, 6, 4)
    entry = dataclasses.replace(entry, task=dataclasses.replace(entry.task, name=HOSTILE_NAME))
    plan = Plan(entry.task.name, "reference", entry.reference_plan)
    out = write_viewer(entry.task, plan, tmp_path_factory.mktemp("viewer") / "view.html", frames_per_move=6)
    return entry, out


def test_page_is_one_file_with_everything_inlined(viewer_file):
    _entry, out = viewer_file
    text = out.read_text()
    assert "<script src" not in text and "<link" not in text
    assert "var THREE=" in text and "window.reconfigViewer" in text


def test_viewer_loads_in_chromium_with_one_mesh_per_module(page, viewer_file, tmp_path):
    entry, out = viewer_file
    page.call("Page.navigate", session=True, url=out.as_uri())
    page.wait_for("window.reconfigViewer && window.reconfigViewer.ready && window.reconfigViewer.renderedFrames() > 2")
    assert page.errors == []
    assert [u for u in page.requests if not u.startswith(("file:", "data:", "blob:"))] == [], "fetched at view time"
    assert page.evaluate("reconfigViewer.countMeshes('module')") == entry.task.n_modules
    assert page.evaluate("reconfigViewer.countMeshes('ghost')") == len(entry.task.goal)
    n = page.evaluate("reconfigViewer.frames")
    assert n == len(json.loads(out.read_text().split('type="application/json">')[1].split("</script>")[0])["frames"])
    first = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=np.int16)
    page.evaluate(f"reconfigViewer.setFrame({n - 1})")
    page.wait_for(f"reconfigViewer.frame() === {n - 1}")
    time.sleep(0.3)  # let requestAnimationFrame draw the new frame
    png = page.screenshot()
    (tmp_path / "viewer.png").write_bytes(png)
    if os.environ.get("RECONFIG_KEEP_SCREENSHOT"):
        shutil.copy(tmp_path / "viewer.png", os.environ["RECONFIG_KEEP_SCREENSHOT"])
    last = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    assert first.shape[0] > 100 and first.std() > 5, "screenshot is blank"
    assert np.abs(first - last).sum() > 0, "scrubbing to the last frame changed nothing"
    assert page.errors == []


def test_html_page_escapes_script_end_in_data():
    entry = generate.scrambled_task(1, 4, 2)
    from reconfig.view.playback import Playback

    data = scene_data(Playback(entry.task, Plan("x</script><b>", "p", entry.reference_plan), frames_per_move=2))
    for name in ("evil</script><script>alert(1)</script>", HOSTILE_NAME):
        data["task"] = name
        page = html_page(data)
        assert page.count("</script>") == 3  # data, three.js, viewer: the task name cannot close a tag
        assert page.count("<!--") == 0 and page.count("<script") == 3  # nor keep the data script open
        payload = page.split('type="application/json">')[1].split("</script>")[0]
        assert json.loads(payload) == data
        assert f"<title>reconfig viewer: {html.escape(name)} (p)</title>" in page


def test_viewer_with_arm_motion_in_chromium(page, tmp_path):
    from reconfig.arm import handling

    entry = generate.scrambled_task(3, 5, 2)
    plan = Plan(entry.task.name, "reference", entry.reference_plan)
    motion = handling.execute_plan(entry.task, plan.actions)
    out = write_viewer(entry.task, plan, tmp_path / "arm.html", motion, max_frames=60)
    page.errors.clear()
    page.call("Page.navigate", session=True, url=out.as_uri() + "#frame=30")
    page.wait_for("window.reconfigViewer && window.reconfigViewer.ready && window.reconfigViewer.renderedFrames() > 2")
    assert page.errors == []
    assert page.evaluate("reconfigViewer.frame()") == 30
    assert page.evaluate("reconfigViewer.countMeshes('module')") == entry.task.n_modules
    assert page.evaluate("reconfigViewer.countMeshes('arm')") == 4 + 5  # links between 5 joint points
