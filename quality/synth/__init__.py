"""Synthetic PV-plant captures with controllable defects, deterministic from a seed."""

from quality.synth.render import Defects, Glare, Kind, render
from quality.synth.scene import Scene, Target, random_scene

__all__ = ["Defects", "Glare", "Kind", "Scene", "Target", "random_scene", "render"]
