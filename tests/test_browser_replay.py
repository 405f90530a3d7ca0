"""A recorded meshcat replay, opened in a real browser (headless Chromium, no network).

``psp_opt.sim.playback.playback`` records a 4-step stair walk into a self-contained page.
Chromium (Debian's ``chromium``; ``.ci/run`` installs it) opens the page at two animation
times (``replay.html#t=...``, paused there) and takes screenshots, which must show the
robot and the terrain (not a blank canvas), the robot in another place at the later time
(fixed camera), and, with the camera following it, the robot staying in view. The page may
load nothing but itself and ``data:`` URLs. Outside CI a missing Chromium skips the test; in
CI (``CI=true``) it fails.
"""

from __future__ import annotations

import io
import os
import re

import numpy as np
import pytest

pytest.importorskip("pydrake")

from browser_cdp import HeadlessChromium, find_chromium  # noqa: E402
from PIL import Image  # noqa: E402

from psp_opt.planning import plan_walk  # noqa: E402
from psp_opt.terrain.generators import make_terrain  # noqa: E402

SIZE_PX = (800, 600)


@pytest.fixture(scope="module")
def chromium() -> str:
    path = find_chromium()
    if path is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is not installed in CI (.ci/run installs Debian's chromium)")
        pytest.skip("chromium is not installed (apt-get install chromium); CI installs it")
    return path


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    from psp_opt.sim.playback import playback

    plan = plan_walk(make_terrain("stairs", 4, seed=0), 4)
    path = tmp_path_factory.mktemp("replay") / "replay.html"
    playback(plan, record_html=path, frame_period_s=0.04)
    return plan, path


def _pixels(png: bytes) -> np.ndarray:
    image = Image.open(io.BytesIO(png)).convert("RGB")
    assert image.size == SIZE_PX
    return np.asarray(image, dtype=float) / 255.0


def _torso(img: np.ndarray) -> np.ndarray:
    """Mask of the torso's blue (rgba 0.2 0.4 0.8, shaded)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (b > 0.45) & (b - r > 0.25) & (b - g > 0.12)


def _terrain(img: np.ndarray) -> np.ndarray:
    """Mask of the blocks' brown (rgba 0.55 0.5 0.45, shaded): red > green > blue."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r - b > 0.06) & (r > g) & (g > b)


def _centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


def _changed(a: np.ndarray, b: np.ndarray) -> int:
    """How many pixels differ by more than 0.1 in a channel."""
    return int((np.abs(a - b).max(axis=2) > 0.1).sum())


def test_the_replay_needs_no_network(replay):
    _, path = replay
    html = path.read_text(encoding="utf-8")
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=[\"']?(https?:)?//", html)
    assert 'id="meshcat-pane"' in html and "viewer.animator" in html


def test_replay_draws_the_robot_on_the_terrain_and_it_moves(chromium, replay, tmp_path):
    plan, path = replay
    t1, t2 = 0.3, round(plan.duration_s - 0.3, 2)
    shots = {}
    with HeadlessChromium(chromium, tmp_path / "profile") as browser:
        for key, t, follow in (("early", t1, "0"), ("late", t2, "0"), ("followed", t2, "1")):
            url = f"{path.as_uri()}#t={t}&follow={follow}"
            png = browser.screenshot(url, f"document.title == 'psp replay t={t}'", SIZE_PX)
            (tmp_path / f"{key}.png").write_bytes(png)  # kept for a look when it fails
            shots[key] = _pixels(png)
        requests = list(browser.requests)
        errors = list(browser.console_errors)
    assert not errors, errors
    outside = [u for u in requests if not u.startswith(("file:", "data:", "blob:"))]
    assert not outside, f"the replay asked the network for {outside[:3]}"

    for key, img in shots.items():
        # not a blank canvas: the robot's torso and a good part of the terrain are drawn
        assert _torso(img).sum() > 150, f"{key}: no robot drawn"
        assert _terrain(img).mean() > 0.03, f"{key}: no terrain drawn"
        assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 500, key

    # fixed camera: the robot walked across the picture between the two times
    early, late = _centroid(_torso(shots["early"])), _centroid(_torso(shots["late"]))
    walked_px = float(np.linalg.norm(late - early))
    assert walked_px > 60, f"the robot moved {walked_px:.0f} px between t={t1} and t={t2} s"
    assert _changed(shots["late"], shots["early"]) > 2000

    # following camera: the robot is where it started in the picture, the scene moved
    followed = _centroid(_torso(shots["followed"]))
    assert np.linalg.norm(followed - early) < 0.5 * walked_px
    assert _changed(shots["followed"], shots["late"]) > 2000


def test_live_viewer_shows_the_robot(chromium, tmp_path):
    from test_playback_live import LiveViewer

    plan_path = tmp_path / "plan.json"
    plan_walk(make_terrain("stairs", 3, seed=0), 3).to_json(plan_path)
    with LiveViewer(plan_path) as viewer:
        with HeadlessChromium(chromium, tmp_path / "profile") as browser:
            png = browser.screenshot(viewer.url, "viewer.animator.duration > 0", SIZE_PX)
            requests = list(browser.requests)
        (tmp_path / "live.png").write_bytes(png)
        code, _, err = viewer.interrupt()
    assert code == 0, err[-2000:]
    assert all(u.startswith((viewer.url, "data:", "blob:")) for u in requests), requests[:3]
    img = _pixels(png)
    assert _torso(img).sum() > 30, "the live viewer shows no robot"
    assert _terrain(img).mean() > 0.01, "the live viewer shows no terrain"
