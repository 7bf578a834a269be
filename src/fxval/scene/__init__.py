"""Scene description (TOML or embedded), validated into a typed model, and its triangle geometry."""

from fxval.scene.model import Scene
from fxval.scene.load import load_scene, scene_names

__all__ = ["Scene", "load_scene", "scene_names"]
