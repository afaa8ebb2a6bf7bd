"""The render request of a stream's frame: its controls within the server's bounds, a preview's
reduced, a path-traced view fitted to the path budget, and the reference it is measured against."""

from __future__ import annotations

import math

from renderer.fields import check_value
from renderer.methods import DEFAULT_METHOD, VISIBILITY_MAP_VIEWS
from renderer.request import FIELDS, RenderRequest
from server.requests import build_request
from server.state import AppState
from server.stream.controls import Controls
from server.stream.reference import fit_paths, fit_reference_spp, path_traced


def frame_request(state: AppState, controls: Controls, preview: bool = False) -> RenderRequest:
    """The render request of `controls` within the server's bounds (raises naming the field); a
    preview's at the reduced resolution and VPL count."""
    settings = state.settings
    data = controls.request_fields()
    if path_traced(data.get("method") or DEFAULT_METHOD):  # the largest frame the path budget allows
        for key in ("width", "height", "reference_spp"):  # checked first: fit_paths reads them as integers
            if key in data:
                check_value(key, data[key], FIELDS[key])
        fit_paths(data, settings.max_reference_paths)
    if preview:
        divisor = settings.preview_divisor
        data["width"] = max(16, int(data.get("width", 512)) // divisor)
        data["height"] = max(16, int(data.get("height", 512)) // divisor)
        data["vpl_count"] = min(int(data.get("vpl_count", 256)), settings.preview_vpl_count)
        data["near_field"] = 0.0  # 2-4 ms of a 40-90 ms preview; a drag's frames hide creases' detail anyway
        # The light's maps shrink with the frame: a light drag reruns them every frame, and in the big
        # scenes they were most of a preview's time (Sibenik: shadow 24 + RSM 36 of 114 ms).
        for key in ("shadow_map_size", "rsm_size"):
            size = int(data.get(key) or FIELDS[key].default)
            least = max(int(FIELDS[key].lo or 1), 1 << math.isqrt(max(data["vpl_count"], 1) - 1).bit_length())
            data[key] = max(least, 1 << (max(size // divisor, 1).bit_length() - 1))  # a power of two
    # A tile the atlas no longer has (fewer VPLs, a preview): the whole atlas; a view that is no atlas
    # (the user went on to another view): no tile, which the controls keep for a return to the atlas.
    # Bad values (a count under 1 too) are the request's to refuse, naming their field.
    vpls, bounces, tile = (data.get(key, FIELDS[key].default) for key in ("vpl_count", "bounces", "ism_tile"))
    most = FIELDS["ism_tile"].hi  # past the field's own bound it is the request's to refuse
    if (all(type(v) is int for v in (vpls, bounces, tile)) and min(vpls, bounces) >= 1
            and vpls * bounces <= tile <= (most if most is not None else tile)):
        data.pop("ism_tile")
    if "ism_tile" in data and data.get("view", FIELDS["view"].default) not in VISIBILITY_MAP_VIEWS:
        check_value("ism_tile", data.pop("ism_tile"), FIELDS["ism_tile"])  # kept for later, so valid now
    request = build_request(state, data)
    if path_traced(request.method):
        return request
    # The frames find their reference in the cache by its samples per pixel: those the view's
    # reference was path traced with (ViewReference.start fits them to the path budget), not the
    # control's (at Fit's 640x640, 163 of 256: the frames never carried metrics).
    return fit_reference_spp(request, settings.max_reference_paths)
