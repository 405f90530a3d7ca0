"""What the meshcat scene shows besides the robot, and how replays are served and written.

* the reference path and footholds (:func:`draw_reference`), an overview camera
  (:func:`frame_camera`) and the close view a replay starts from (:func:`start_camera`);
* a Meshcat for recording that does not announce a URL that dies with the process
  (:func:`recording_meshcat`), and one served on localhost for a live viewer
  (:func:`live_meshcat`);
* the self-contained replay page (:func:`replay_html`, :func:`write_replay`): Drake's
  StaticHtml, which embeds three.js and every recorded command (no network), plus a small
  script whose camera follows the robot and by which ``replay.html#t=2.5`` opens paused at
  2.5 s.
"""

from __future__ import annotations

import contextlib
import logging

import numpy as np
from pydrake.math import RigidTransform

from psp_opt.planning.automaton import Stance
from psp_opt.sim.reference import SampledReference


def draw_reference(meshcat, reference: SampledReference, prefix: str = "/reference") -> None:
    """Draw the reference CoM path (line) and the planned footholds (spheres) in meshcat."""
    from pydrake.geometry import Rgba, Sphere

    meshcat.SetLine(f"{prefix}/com", np.asarray(reference.com_W).T, 2.0, Rgba(0.1, 0.7, 0.2, 1))
    for k, iv in enumerate(reference.intervals):
        path = f"{prefix}/footholds/{k}"
        color = Rgba(0.9, 0.2, 0.2, 0.8) if iv.foot == Stance.RIGHT else Rgba(0.2, 0.2, 0.9, 0.8)
        meshcat.SetObject(path, Sphere(0.025), color)
        meshcat.SetTransform(path, RigidTransform(np.asarray(iv.foothold_W, float)))
    frame_camera(meshcat, np.asarray(reference.com_W))


def frame_camera(meshcat, points_W: np.ndarray) -> None:
    """Point meshcat's camera at the middle of ``points_W`` (N, 3) from behind-left, above.

    The camera sits back far enough to see the whole path (the pose is part of the scene, so
    StaticHtml replays open framed too).
    """
    lo, hi = points_W.min(axis=0), points_W.max(axis=0)
    target = 0.5 * (lo + hi)
    target[2] = lo[2] - 0.5
    span = max(float(np.max(hi[:2] - lo[:2])), 2.0)
    camera = target + np.array([-0.35 * span, -0.9 * span, 0.6 * span])
    meshcat.SetCameraPose(camera, target)


FOLLOW_PATH = "/drake/visualizer/psp_biped/torso"
"""The scene path the replay's camera follows: the torso as MeshcatVisualizer draws it."""
FOLLOW_CAMERA_OFFSET_M = (-1.1, -2.4, 0.8)
"""Where a replay's camera starts from the robot's CoM (world x, y, z; m): behind-left, above."""
FOLLOW_TARGET_DROP_M = 0.45
"""How far below the CoM the replay's camera looks (m): the legs and feet stay in view."""

# Appended to Drake's StaticHtml page. Once the recorded animation is loaded, the camera and
# its orbit target are moved, at every render, by how far the followed body moved since the
# animation's start (the user can still orbit and zoom around it); replay.html#t=2.5 opens
# the replay paused at 2.5 s (the page's title then becomes "psp replay t=2.5");
# &follow=0 keeps the camera where it starts.
REPLAY_SCRIPT = """
<script>
(function () {
  var FOLLOW_PATH = "%(follow_path)s";
  var query = new URLSearchParams(window.location.hash.slice(1));
  var wait = setInterval(function () {
    var animator = viewer.animator;
    if (!(animator.duration > 0)) { return; }
    clearInterval(wait);
    if (FOLLOW_PATH !== "" && query.get("follow") !== "0") {
      var body = viewer.scene_tree.find(FOLLOW_PATH.split("/").filter(Boolean)).object;
      var here = viewer.camera.position.clone();
      animator.seek(0);
      var last = body.getWorldPosition(here.clone());
      viewer.render_callback = function () {
        body.getWorldPosition(here);
        viewer.camera.position.add(here).sub(last);
        viewer.controls.target.add(here).sub(last);
        last.copy(here);
      };
    }
    if (query.has("t")) {
      var t = parseFloat(query.get("t"));
      animator.pause();
      animator.seek(t);
      animator.display_progress(t);
      window.requestAnimationFrame(function () {
        window.requestAnimationFrame(function () {
          document.title = "psp replay t=" + query.get("t");
        });
      });
    }
  }, 20);
})();
</script>
"""


@contextlib.contextmanager
def _quiet_drake_info():
    """Drop Drake's INFO messages (Meshcat's "listening for connections at" URL) inside."""
    logger = logging.getLogger("drake")
    old = logger.level
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(old)


def recording_meshcat():
    """A Meshcat on a free port for recording a replay, without announcing its URL.

    Its server lives only as long as the process, so its address is of no use to a user who
    asked for a replay file: Drake's "Meshcat listening at ..." line is not printed.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.port = 0
    with _quiet_drake_info():
        return Meshcat(params)


def live_meshcat(port: int | None = None):
    """A Meshcat served on localhost (``port``, default: the first free one from 7000).

    The caller prints its :meth:`web_url` (Drake's own announcement is dropped).
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = "localhost"
    if port is not None:
        params.port = port
    with _quiet_drake_info():
        return Meshcat(params)


def start_camera(meshcat, com_W) -> None:
    """Point the camera at the robot's first CoM ``com_W`` (3,) from
    :data:`FOLLOW_CAMERA_OFFSET_M`, looking :data:`FOLLOW_TARGET_DROP_M` below it: the view
    a replay page starts from and then follows (:func:`replay_html`)."""
    com_W = np.asarray(com_W, float)
    target = com_W - np.array([0.0, 0.0, FOLLOW_TARGET_DROP_M])
    meshcat.SetCameraPose(com_W + np.asarray(FOLLOW_CAMERA_OFFSET_M), target)


def replay_html(meshcat, follow_path: str = FOLLOW_PATH) -> str:
    """The self-contained replay page of ``meshcat``: Drake's StaticHtml (three.js and every
    recorded command embedded) with :data:`REPLAY_SCRIPT`, whose camera follows
    ``follow_path`` ("" for a fixed camera) and which opens at ``#t=SECONDS`` if asked."""
    if not all(c.isalnum() or c in "/_-" for c in follow_path):
        raise ValueError(f"follow_path {follow_path!r}: letters, digits, '/', '_', '-' only")
    script = REPLAY_SCRIPT % {"follow_path": follow_path}
    html = meshcat.StaticHtml()
    end = html.rfind("</body>")
    return html[:end] + script + html[end:] if end >= 0 else html + script


def write_replay(meshcat, path, follow_path: str = FOLLOW_PATH) -> None:
    """Write :func:`replay_html` to ``path`` (atomically)."""
    from psp_opt.files import write_text

    write_text(path, replay_html(meshcat, follow_path))
