"""GI methods: the GL-free catalogue (catalog.py) and the raster pass lists (raster.py, imported on use)."""

from __future__ import annotations

from renderer.methods.catalog import (
    DEFAULT_METHOD,
    METHOD_NAMES,
    METHODS,
    PATH_TRACED,
    RADIANCE_VIEWS,
    RASTER,
    Method,
    all_views,
    describe_methods,
    method,
    view_legends,
)

__all__ = [
    "DEFAULT_METHOD", "METHODS", "METHOD_NAMES", "PATH_TRACED", "RADIANCE_VIEWS", "RASTER", "Method", "all_views",
    "describe_methods", "method", "view_legends",
]

# Transitional names for code being moved to the descriptors (removed when the stream package lands).
REFERENCE = "reference"


def views_of(name: str) -> tuple[str, ...]:
    return method(name).views
