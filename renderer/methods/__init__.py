"""GI methods, one module each: a method is its ordered pass list; its views are the slots it declares.

``METHODS`` maps a request's ``method`` to its module. Adding a method is adding a module here that
defines ``build_passes()`` and a one-line ``DESCRIPTION``.
"""

from __future__ import annotations

from functools import cache
from types import ModuleType

from renderer.methods import ir, ism, rsm
from renderer.pipeline import RenderPass, Slot

METHODS: dict[str, ModuleType] = {"ism": ism, "rsm": rsm, "ir": ir}
DEFAULT_METHOD = "ism"
# The path-traced reference (renderer/reference.py): not a GL pipeline, it runs in a process pool.
REFERENCE = "reference"
REFERENCE_VIEWS = ("final", "indirect", "direct")
METHOD_NAMES = (*METHODS, REFERENCE)


def build_passes(method: str) -> list[RenderPass]:
    """A fresh pass list of `method`, in execution order."""
    return METHODS[method].build_passes()


@cache
def slots_of(method: str) -> tuple[Slot, ...]:
    """Every slot a method's passes write (what its pipeline allocates)."""
    return tuple(slot for p in build_passes(method) for slot in p.outputs)


@cache
def views_of(method: str) -> tuple[str, ...]:
    """The views of a method: its radiance slots from the last pass back (so ``final`` leads), then
    its buffers in pipeline order."""
    if method == REFERENCE:
        return REFERENCE_VIEWS
    passes = build_passes(method)
    radiance = [s.view_name for p in reversed(passes) for s in p.outputs if s.view == "radiance"]
    buffers = [s.view_name for p in passes for s in p.outputs if s.view not in (None, "radiance")]
    return (*radiance, *buffers)


@cache
def all_views() -> tuple[str, ...]:
    """Every method's views, without repeats (the request's ``view`` choices)."""
    return tuple(dict.fromkeys(view for method in METHOD_NAMES for view in views_of(method)))
