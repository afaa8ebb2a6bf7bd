"""Scenes: the model, the built-in Cornell box, file loaders and presets, the point cloud, moved
objects, and the GPU copy (gpu.py, the one module here that needs GL)."""

from __future__ import annotations

from renderer.scenes.cornell import BUILTIN_SCENES, CORNELL_OBJECTS, build_cornell_box
from renderer.scenes.loaders import SCENE_SUFFIXES, SCENES_DIR, load_scene, load_scene_file, resolve_scene_path
from renderer.scenes.model import Material, Scene, make_scene
from renderer.scenes.presets import SCENE_PRESETS, ScenePreset

__all__ = [
    "BUILTIN_SCENES", "CORNELL_OBJECTS", "SCENE_PRESETS", "SCENE_SUFFIXES", "SCENES_DIR", "Material", "Scene",
    "ScenePreset", "build_cornell_box", "load_scene", "load_scene_file", "make_scene", "resolve_scene_path",
]
