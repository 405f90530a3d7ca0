"""The live playback viewer: served on localhost, its URL printed, serving until Ctrl-C.

A subprocess runs :func:`psp_opt.sim.playback.serve_playback` (what ``psp playback plan.json``
without ``--record`` runs) on a 3-step plan. The test waits for the printed URL, fetches the
viewer page from it, and interrupts the process with SIGINT as Ctrl-C would: it must stop
serving at once and exit normally. ``tests/test_browser_replay.py`` opens such a live viewer
in Chromium.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
import urllib.request

import pytest

pytest.importorskip("pydrake")

from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

URL = re.compile(r"http://localhost:(\d+)")
SERVE = (
    "import sys\n"
    "from psp_opt.plan import Plan\n"
    "from psp_opt.sim.playback import serve_playback\n"
    "errors = serve_playback(Plan.from_json(sys.argv[1]), frame_period_s=0.05)\n"
    "print(f'stopped after {errors.size} frames', flush=True)\n"
)


class LiveViewer:
    """``serve_playback`` of ``plan_path`` in a subprocess; ``url`` once it is serving."""

    def __init__(self, plan_path, timeout_s: float = 60.0):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", SERVE, str(plan_path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        deadline = time.monotonic() + timeout_s
        self.url = None
        while self.url is None and time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.lines.append(line)
            match = URL.search(line)
            if match:
                self.url = match.group(0)
        if self.url is None:
            self.proc.kill()
            _, err = self.proc.communicate(timeout=10)
            raise AssertionError(f"no URL printed: {self.lines} {err[-2000:]}")

    def interrupt(self) -> tuple[int, str, str]:
        """Ctrl-C: SIGINT, then the exit code, the rest of stdout and stderr."""
        self.proc.send_signal(signal.SIGINT)
        try:
            out, err = self.proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate(timeout=10)
            raise AssertionError("still serving 20 s after Ctrl-C") from None
        return self.proc.returncode, out, err

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate(timeout=10)


@pytest.fixture(scope="module")
def plan_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("live") / "plan.json"
    plan_walk(make_terrain("stairs", 3, seed=0), 3).to_json(path)
    return path


def test_live_viewer_prints_its_url_and_serves_until_ctrl_c(plan_path):
    with LiveViewer(plan_path) as viewer:
        (line,) = viewer.lines[-1:]
        assert "Ctrl-C" in line and "frames" in line
        time.sleep(1.5)  # still serving after the replay was published
        assert viewer.proc.poll() is None
        with urllib.request.urlopen(viewer.url, timeout=10) as page:
            assert page.status == 200
            assert "meshcat" in page.read().decode("utf-8", "replace").lower()
        code, out, err = viewer.interrupt()
    assert code == 0, err[-2000:]
    assert "stopped after" in out
    assert "Traceback" not in err
    # the URL printed is the only one: Drake's own "listening at" line is not printed
    assert not URL.search(err)
