"""replay.html's camera that follows the robot.

Drake's recording animates the bodies' transforms, not the camera: an animated /Cameras/default
moves the camera but not the orbit controls' target, so the view turns back to where the robot
was. Instead a short script is added to the page: on every frame it moves the camera and its
target by the base's displacement since the last frame (in the camera parent's frame, which
Meshcat rotates to y-up). The robot stays where the opening view put it, at the live view's
distance, and a person can still orbit and zoom around it.
"""

from __future__ import annotations

import json

import numpy as np
from pydrake.geometry import Meshcat

from hybrid_drake.app.live_markers import follow_camera

FOLLOW_SCRIPT = """<script>
(() => {
  const path = %s, THREE = MeshCat.THREE, base_animate = viewer.animate;
  let last = null;
  viewer.animate = function() {
    base_animate();
    const node = viewer.scene_tree.find(path).object, camera = viewer.camera;
    if (!node || !camera.parent) { return; }
    const p = camera.parent.worldToLocal(node.getWorldPosition(new THREE.Vector3()));
    if (last !== null && p.distanceToSquared(last) > 1e-12) {
      const d = p.clone().sub(last);
      camera.position.add(d);
      viewer.controls.target.add(d);
      viewer.controls.update();
      viewer.set_dirty();
    }
    last = p;
  };
})();
</script>
"""


def follow_script(base_path: str) -> str:
    """The page script that keeps the camera at a fixed offset from the scene object at `base_path`
    (a Meshcat path such as /drake/visualizer/<model>/<base body>)."""
    parts = [s for s in base_path.split("/") if s]
    return FOLLOW_SCRIPT % json.dumps(parts)


def replay_html(meshcat: Meshcat, base_path: str, base_xyz: np.ndarray) -> str:
    """The recording as a self-contained page whose camera starts at the live view's offset from the
    base's first position and then follows it."""
    follow_camera(meshcat, base_xyz[0])
    html = meshcat.StaticHtml()
    at = html.rfind("</body>")
    if at < 0:
        raise RuntimeError("Meshcat's StaticHtml has no </body>: cannot add the follow camera")
    return html[:at] + follow_script(base_path) + html[at:]
