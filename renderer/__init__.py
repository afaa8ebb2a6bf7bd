"""Real-time one-bounce global illumination with imperfect shadow maps, on a headless GL context.

Public API::

    from renderer import Renderer, parse_request
    renderer = Renderer()
    result = renderer.render(parse_request({"scene": "cornell_box", "vpl_count": 256}))
    result.linear   # (H, W, 3) float32 radiance, row 0 at the top
    result.display  # (H, W, 3) uint8 sRGB
    result.timings.passes  # {pass name: ms}
"""

from renderer.request import Camera, RenderRequest, RequestError, SpotLight, load_request, parse_request

__all__ = [
    "Camera", "RenderRequest", "RenderResult", "Renderer", "RequestError", "SpotLight", "load_request",
    "parse_request",
]


def __getattr__(name: str) -> object:
    # Renderer pulls in moderngl; import it lazily so request validation works without GL.
    if name in ("Renderer", "RenderResult"):
        from renderer import renderer as module

        return getattr(module, name)
    raise AttributeError(name)
