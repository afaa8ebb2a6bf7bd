"""An OBJ's objects: what its lines declare (read before it is parsed) and which of its ``o`` / ``g``
groups become the scene's movable objects.

The objects of an OBJ are its ``o`` groups when it has two or more of them holding faces, else its ``g``
groups when it has two or more, each with whatever material(s) its faces use (several groups may share
one). Faces before the file's first ``o`` (``g``) line are a group of their own, named after the file.
A file whose faces all sit in one group is that one object. The objects are the file's materials when:

- it has no ``o`` or ``g`` line at all (one object named after the file if it has one material);
- a ``g`` line with faces names several groups (``g wall left``: its faces are in each, so the groups do
  not partition the faces);
- a group's faces use a material named like another group of the file: its group lines trail the faces
  they mean (the Williams College ``CornellBox-Original.obj`` writes ``g shortBox`` after the short
  box's faces, which by the OBJ rules belong to ``leftWall``; its materials carry the intended names).

Names are made safe for a request's ``objects`` keys and the page's URL fragment (letters, digits,
``_`` and ``-``, at most 64 characters) and unique (``_2``, ``_3``, ... where two would read alike).
trimesh keeps no group names, so the chosen groups are loaded from the file's bytes with each group line
rewritten to ``o <index>`` (:func:`tagged_text`): each loaded part's geometry name starts with its index.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from renderer.scenes.model import SceneLimits

GROUP_KINDS = ("o", "g")
MAX_NAME = 64
_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")
_GROUP_LINE = re.compile(rb"^([og])(?:[ \t\r][^\n]*)?$", re.MULTILINE)


@dataclass
class ObjGroup:
    """One ``o`` or ``g`` group holding faces: its name as written (None: the faces before the first
    line of its kind), its triangles after fan triangulation, the materials its faces use."""

    name: str | None
    triangles: int = 0
    materials: set[str | None] = field(default_factory=set)
    several: bool = False  # a `g` line naming several groups held some of its faces


@dataclass
class ObjSummary:
    """What an OBJ declares: per group kind (``o``, ``g``) its groups holding faces in file order, whether
    it has a line of that kind at all, the materials its faces use in the order of their first face,
    its material libraries, its vertices and triangles."""

    groups: dict[str, list[ObjGroup]] = field(default_factory=lambda: {kind: [] for kind in GROUP_KINDS})
    has_lines: dict[str, bool] = field(default_factory=lambda: dict.fromkeys(GROUP_KINDS, False))
    materials: list[str | None] = field(default_factory=list)
    libraries: list[str] = field(default_factory=list)
    vertices: int = 0
    triangles: int = 0


def _group_line(line: str) -> tuple[str, str] | None:
    """(kind, name) of an ``o`` / ``g`` line (a bare ``g`` is the default group), else None."""
    if line[:2] in ("o ", "g ", "o\t", "g\t") or line.rstrip() in GROUP_KINDS:
        return line[0], line[1:].strip() or "default"
    return None


def scan_obj(path: Path, limits: SceneLimits) -> ObjSummary:
    """One pass over the OBJ's lines, stopped as soon as a count is over its bound."""
    summary = ObjSummary()
    found: dict[str, dict[str | None, ObjGroup]] = {kind: {} for kind in GROUP_KINDS}
    current: dict[str, str | None] = dict.fromkeys(GROUP_KINDS)
    several, material = False, None
    materials: dict[str | None, None] = {}
    targets: list[ObjGroup] = []  # the groups the faces since `since` triangles belong to (filled lazily)

    def flush() -> None:  # credit the faces since the last group or material line to their groups
        for group in targets:
            group.triangles += summary.triangles - since
        targets.clear()

    since = 0
    with path.open(encoding="utf-8", errors="replace") as lines:
        for line in lines:
            if line.startswith("v "):
                summary.vertices += 1
            elif line.startswith("f "):
                if not targets:
                    targets += [found[kind].setdefault(current[kind], ObjGroup(current[kind])) for kind in GROUP_KINDS]
                    for group in targets:
                        group.materials.add(material)
                    targets[GROUP_KINDS.index("g")].several |= several
                    materials.setdefault(material)
                    since = summary.triangles
                summary.triangles += max(len(line.split()) - 3, 0)
            elif line.startswith("usemtl"):
                flush()
                material = line[6:].strip() or None
            elif (directive := _group_line(line)) is not None:
                flush()
                kind, name = directive
                current[kind], summary.has_lines[kind] = name, True
                several = len(name.split()) > 1 if kind == "g" else several
            elif line.startswith("mtllib"):
                summary.libraries += line.split()[1:2]
            if summary.triangles > limits.max_triangles or summary.vertices > limits.max_vertices:
                limits.check_counts(path.name, summary.vertices, summary.triangles)
    flush()
    summary.groups = {kind: [g for g in found[kind].values() if g.triangles] for kind in GROUP_KINDS}
    summary.materials = list(materials)
    return summary


def _partition(groups: list[ObjGroup]) -> bool:
    """Whether these groups stand for the file's objects (see the module's docstring)."""
    names = {group.name for group in groups}
    return not any(group.several or any(m in names and m != group.name for m in group.materials)
                   for group in groups)


def chosen_groups(summary: ObjSummary) -> tuple[str, list[ObjGroup]] | None:
    """The group kind and groups that are the file's objects, None where its materials are. One group
    holding every face is returned too (the file is then one object)."""
    for kind in GROUP_KINDS:
        groups = summary.groups[kind]
        if len(groups) >= 2 and _partition(groups):
            return kind, groups
    for kind in GROUP_KINDS:
        groups = summary.groups[kind]
        if len(groups) == 1 and summary.has_lines[kind] and groups[0].name is not None:
            return kind, groups
    return None


def group_names(groups: list[ObjGroup], stem: str) -> list[str]:
    """The object names of `groups` (the faces before the first line: the file's stem), safe and unique."""
    return safe_names([group.name if group.name is not None else stem for group in groups])


def tagged_text(data: bytes, kind: str, groups: list[ObjGroup]) -> bytes:
    """The OBJ's bytes with each `kind` line rewritten to ``o <index of its group>`` (the other kind's
    lines blanked), and an ``o`` line for the faces before the first: trimesh, splitting at each ``o``,
    then names every part it loads ``<index>`` or ``<index>_<material>``."""
    index = {group.name: i for i, group in enumerate(groups)}

    def rewrite(match: re.Match[bytes]) -> bytes:
        if match.group(1).decode() != kind:
            return b""
        parsed = _group_line(match.group(0).decode(errors="replace"))
        return f"o {index.get(parsed[1] if parsed else None, len(groups))}".encode()

    return f"o {index.get(None, len(groups))}\n".encode() + _GROUP_LINE.sub(rewrite, data)


def tag_of(geometry_name: str) -> int | None:
    """The group index a part loaded from :func:`tagged_text` carries, None if it carries none."""
    head = geometry_name.split("_", 1)[0]
    return int(head) if head.isdigit() else None


def safe_names(raw: list[str]) -> list[str]:
    """`raw` names as object names: letters, digits, ``_`` and ``-`` (other runs become ``_``), at most
    MAX_NAME characters, never empty, and unique: equal names stay equal, different ones stay
    different (a ``_2``, ``_3``, ... suffix where two would read alike)."""
    given: dict[str, str] = {}
    taken: set[str] = set()
    for name in raw:
        if name in given:
            continue
        base = _UNSAFE.sub("_", name).strip("_")[:MAX_NAME] or "object"
        candidate, suffix = base, 1
        while candidate in taken:
            suffix += 1
            candidate = f"{base[:MAX_NAME - len(str(suffix)) - 1]}_{suffix}"
        given[name] = candidate
        taken.add(candidate)
    return [given[name] for name in raw]
