"""Synthetic PV-plant captures with controllable defects, deterministic from a seed.

Two generators share one capture pipeline (glare, optics, motion, exposure, noise):
`render` draws a random nadir plant view for a seed (labelled sets, calibration), and
`render_view` draws what a camera sees of a real plant: give it the 3×3 homography from
ground ENU metres to pixels (`survey.projection.ground_to_image(camera, pose)`), the
frame size, the plant's table polygons in ENU metres, the kind and the defects.
"""

from quality.synth.render import Defects, Glare, Kind, render
from quality.synth.scene import Scene, Target, random_scene
from quality.synth.view import ViewScene, render_view

__all__ = ["Defects", "Glare", "Kind", "Scene", "Target", "ViewScene", "random_scene",
           "render", "render_view"]
