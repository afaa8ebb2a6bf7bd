"""The scene catalogue: built-in scenes and the files in the configured folders. Clients pick a scene
by its name here, never by a path."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from renderer.errors import RequestError, quote
from renderer.scenes import BUILTIN_SCENES, SCENE_PRESETS, SCENE_SUFFIXES

MAX_SCENE_FILES = 500


@dataclass(frozen=True)
class SceneEntry:
    name: str  # what clients send: "cornell_box" or "sibenik/sibenik.obj"
    source: str  # what the renderer loads: a built-in name or an absolute path
    builtin: bool
    credits: str


class SceneCatalogue:
    def __init__(self, folders: list[Path]) -> None:
        self.entries: dict[str, SceneEntry] = {}
        for name, build in BUILTIN_SCENES.items():
            self.entries[name] = SceneEntry(name, name, True, build().credits)  # built-ins are cheap to build
        for folder in folders:
            if not folder.is_dir():
                continue
            files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in SCENE_SUFFIXES and p.is_file())
            for path in files[:MAX_SCENE_FILES]:
                name = path.relative_to(folder).as_posix()
                preset = SCENE_PRESETS.get(path.stem.lower())
                self.entries.setdefault(name, SceneEntry(name, str(path.resolve()), False,
                                                         preset.credits if preset else ""))

    def resolve(self, name: str) -> str:
        entry = self.entries.get(name)
        if entry is None:
            raise RequestError("scene", f"unknown scene {quote(name)}; GET /api/scenes lists them")
        return entry.source

    def redact(self, text: str) -> str:
        """`text` with every scene file's path replaced by its catalogue name (errors reach clients)."""
        for entry in self.entries.values():
            if not entry.builtin:
                text = text.replace(entry.source, entry.name)
        return text

    def listing(self) -> list[dict[str, object]]:
        return [{"name": e.name, "builtin": e.builtin, "credits": e.credits} for e in self.entries.values()]
