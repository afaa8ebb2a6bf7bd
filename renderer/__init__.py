"""Real-time one-bounce global illumination with imperfect shadow maps, on a headless GL context.

Public API::

    from renderer import Renderer, parse_request
    renderer = Renderer()
    result = renderer.render(parse_request({"scene": "cornell_box", "vpl_count": 256}))
    result.linear   # (H, W, 3) float32 radiance, row 0 at the top
    result.display  # (H, W, 3) uint8 sRGB
    result.timings.passes  # {pass name: ms}

The package imports nothing by itself: ``renderer.request`` (validation) needs no GL, and
``renderer.renderer`` (moderngl) loads when ``Renderer`` is first asked for.
"""

from __future__ import annotations

from importlib import import_module

_EXPORTS = {
    "Camera": "renderer.camera", "RenderRequest": "renderer.request", "RequestError": "renderer.errors",
    "SpotLight": "renderer.lights", "load_request": "renderer.request", "parse_request": "renderer.request",
    "Renderer": "renderer.renderer", "RenderResult": "renderer.renderer",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> object:
    if name not in _EXPORTS:
        raise AttributeError(name)
    return getattr(import_module(_EXPORTS[name]), name)
