"""A --record replay is a self-contained page that holds a recorded animation of the biped."""

import base64
import re

import msgpack  # a test dependency (pyproject [test])
import pytest

pytest.importorskip("pydrake")

from psp_opt.sim.reference import standing_reference  # noqa: E402
from psp_opt.sim.simulate import SimulationConfig, simulate  # noqa: E402


def _blobs(html: str) -> list[bytes]:
    return [
        base64.b64decode(m)
        for m in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    ]


def test_static_html_holds_torso_animation(tmp_path):
    path = tmp_path / "stand.html"
    res = simulate(standing_reference(0.3), config=SimulationConfig(settle_s=0.0), record_html=path)
    assert not res.fell
    blobs = _blobs(path.read_text())
    animations = [b for b in blobs if b"set_animation" in b]
    assert len(animations) == 1
    anim = animations[0]
    # The animation moves the robot's links, and the reference drawing is in the scene.
    assert b"psp_biped/torso" in anim and b"left_shin" in anim
    assert any(b"/reference/com" in b for b in blobs)
    msg = msgpack.unpackb(anim)
    assert msg["type"] == "set_animation"
    assert len(msg["animations"]) > 5
