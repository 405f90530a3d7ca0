"""Headless Chromium driven over the DevTools protocol on a pipe (no extra package).

Chromium started with ``--remote-debugging-pipe`` reads JSON commands, each ended by a NUL
byte, from its file descriptor 3 and writes answers and events to descriptor 4.
:class:`HeadlessChromium` opens one page per :meth:`screenshot`, waits until a JavaScript
expression is true in it, records every network request the page makes, and returns the
PNG. Used by ``tests/test_browser_replay.py``.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")
FLAGS = (
    "--headless",
    "--no-sandbox",  # CI runs as root
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # WebGL on the CPU
    "--use-angle=swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-quic",
    "--mute-audio",
    # nothing leaves the machine: every host name fails to resolve but loopback's
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost, EXCLUDE 127.0.0.1",
)


def find_chromium() -> str | None:
    """The path of a Chromium (Debian's ``chromium`` first), or None."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def _above_4(fd: int) -> int:
    """``fd`` moved to a descriptor above 4 (close-on-exec), so that the child's dup2 onto 3
    and 4 always copies (dup2 onto itself would keep close-on-exec set)."""
    high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return high


class BrowserError(RuntimeError):
    """Chromium failed, answered with an error, or a page did not get ready in time."""


class HeadlessChromium:
    """A headless Chromium process; use as a context manager."""

    def __init__(self, executable: str, user_data_dir: Path, timeout_s: float = 30.0):
        self.timeout_s = timeout_s
        self.requests: list[str] = []
        self.console_errors: list[str] = []
        to_child_r, self._to_child = map(_above_4, os.pipe())
        self._from_child, from_child_w = map(_above_4, os.pipe())

        def _fds():  # in the child, before exec: its descriptors 3 and 4 are the pipes
            os.dup2(to_child_r, 3)
            os.dup2(from_child_w, 4)

        self.proc = subprocess.Popen(
            [executable, *FLAGS, "--remote-debugging-pipe", f"--user-data-dir={user_data_dir}"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=_fds,
            close_fds=False,
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self._buffer = b""
        self._next_id = 0

    def __enter__(self) -> HeadlessChromium:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self._send("Browser.close")
            except (BrowserError, OSError):
                pass
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass

    # -- the protocol --------------------------------------------------------------------

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError("no answer from Chromium in time")
            ready, _, _ = select.select([self._from_child], [], [], left)
            if ready:
                chunk = os.read(self._from_child, 1 << 20)
                if not chunk:
                    raise BrowserError(f"Chromium exited (code {self.proc.poll()})")
                self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def _event(self, message: dict) -> None:
        method, params = message.get("method"), message.get("params", {})
        if method == "Network.requestWillBeSent":
            self.requests.append(params["request"]["url"])
        elif method == "Runtime.exceptionThrown":
            self.console_errors.append(str(params.get("exceptionDetails", {}).get("text")))

    def _send(self, method: str, session: str | None = None, **params) -> dict:
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        os.write(self._to_child, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + self.timeout_s
        while True:
            answer = self._read_message(deadline)
            if answer.get("id") != self._next_id:
                self._event(answer)
                continue
            if "error" in answer:
                raise BrowserError(f"{method}: {answer['error']}")
            return answer.get("result", {})

    # -- what a test asks ----------------------------------------------------------------

    def screenshot(self, url: str, ready: str, size_px=(800, 600)) -> bytes:
        """Open ``url`` in a new page of ``size_px``, wait until the JavaScript expression
        ``ready`` is true there, and return a PNG of the page."""
        target = self._send("Target.createTarget", url="about:blank")["targetId"]
        session = self._send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        try:
            width, height = size_px
            self._send(
                "Emulation.setDeviceMetricsOverride",
                session,
                width=width,
                height=height,
                deviceScaleFactor=1,
                mobile=False,
            )
            self._send("Network.enable", session)
            self._send("Runtime.enable", session)
            self._send("Page.enable", session)
            self._send("Page.navigate", session, url=url)
            deadline = time.monotonic() + self.timeout_s
            while True:
                answer = self._send(
                    "Runtime.evaluate", session, expression=f"!!({ready})", returnByValue=True
                )
                if answer["result"].get("value") is True:
                    break
                if time.monotonic() > deadline:
                    raise BrowserError(f"{url}: not ready ({ready}) in {self.timeout_s} s")
                time.sleep(0.1)
            shot = self._send("Page.captureScreenshot", session, format="png")
            return base64.b64decode(shot["data"])
        finally:
            self._send("Target.closeTarget", targetId=target)
