"""GI methods: the GL-free catalogue (catalog.py) and the raster pass lists (raster.py, imported on use)."""

from __future__ import annotations

from renderer.methods.catalog import (
    DEFAULT_METHOD,
    METHOD_NAMES,
    METHODS,
    PATH_TRACED,
    RADIANCE_VIEWS,
    RASTER,
    VISIBILITY_MAP_VIEWS,
    Method,
    accumulates,
    all_views,
    describe_methods,
    method,
    view_legends,
)

__all__ = [
    "DEFAULT_METHOD", "METHODS", "METHOD_NAMES", "PATH_TRACED", "RADIANCE_VIEWS", "RASTER", "VISIBILITY_MAP_VIEWS",
    "Method", "accumulates", "all_views", "describe_methods", "method", "view_legends",
]
