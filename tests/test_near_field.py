"""The near field (renderer/passes/near_field.py): every VPL within R_i of a pixel and in front of it is
in that pixel's tile list (a CPU cross-check of the bins; the near field is drawn at every
full-resolution pixel, so a bin covers s x NEAR_TILE of them a side), and with it the interleaved,
reduced-resolution gather comes within the stated error of gathering every VPL at every pixel, creases
and contact lines included."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.layout import NEAR_TILE, NEAR_TILE_CAPACITY
from renderer.request import parse_request
from renderer.tools.reconstruction import compare


@pytest.mark.parametrize("scale", [1, 2])
def test_every_vpl_near_a_pixel_and_facing_it_is_in_its_tile_list(renderer, scale):
    request = parse_request({"width": 128, "height": 128, "vpl_count": 256, "method": "rsm", "indirect_scale": scale,
                             "interleave": 4})
    renderer.render(request)
    frame = renderer.last_frame
    layout = frame.layout
    vpls = renderer.read_vpls(every_generation=True)
    positions = renderer.read_slot("gbuffer.position", flip=False)  # row 0 = GL row 0
    columns, rows = layout.near_tiles
    bins = renderer.read_slot("near.bins").view(np.uint32)
    counts, lists = bins[:columns * rows], bins[columns * rows:].reshape(columns * rows, NEAR_TILE_CAPACITY)
    assert counts.max() <= NEAR_TILE_CAPACITY, "no tile overflowed at this size"
    pixel_angle = 2.0 * math.tan(math.radians(frame.camera.fov_y) / 2.0) / layout.height
    radius = (frame.near_field * frame.interleave * scale * pixel_angle
              * np.linalg.norm(vpls["position"] - frame.eye, axis=1))
    side = NEAR_TILE * scale  # full-resolution pixels a side of a bin
    checked = 0
    for tile in range(columns * rows):
        ty, tx = divmod(tile, columns)
        block = positions[ty * side:(ty + 1) * side, tx * side:(tx + 1) * side].reshape(-1, 4)
        block = block[block[:, 3] != 0, :3]
        if not len(block):
            continue
        d = block[:, None, :] - vpls["position"][None]
        near = (np.linalg.norm(d, axis=2) < radius[None]) & (np.einsum("pvc,vc->pv", d, vpls["normal"]) > 1e-6)
        needed = set(np.flatnonzero(near.any(axis=0) & vpls["valid"]))
        listed = set(lists[tile, :counts[tile]].tolist())
        assert needed <= listed, f"tile {tile} lacks VPLs {sorted(needed - listed)[:5]}"
        # In VPL order (near_sort.comp), not the atomics' order: the near field sums a list in its
        # order, and the same request must give the same bits in another process.
        assert (np.diff(lists[tile, :counts[tile]].astype(np.int64)) > 0).all(), f"tile {tile}'s list is out of order"
        checked += len(needed)
    assert checked > 30  # the box's creases have near VPLs (68 VPL-tile pairs at this size)


_RENDERED: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def default_and_full(renderer, request_fields: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The indirect view after 16 samples at the defaults and as the full gather (interleave 1,
    indirect_scale 1), and the G-buffer's normals (rows from the top, as the images): rendered once per
    request for the tests that measure them (the renders are deterministic)."""
    key = tuple(sorted(request_fields.items()))
    if key not in _RENDERED:
        base = {"vpl_count": 256, "samples": 16, "view": "indirect", **request_fields}
        default = renderer.render(parse_request(base)).linear
        full = renderer.render(parse_request({**base, "interleave": 1, "indirect_scale": 1})).linear
        _RENDERED[key] = (default, full, renderer.read_slot("gbuffer.normal")[..., :3])
    return _RENDERED[key]


@pytest.mark.parametrize(("request_fields", "bounds"), [
    # (rmse, 99.9th percentile 4x4 block) after 16 samples; without the near field 0.066 / 0.47 and
    # 0.079 / 0.64. With near_field 2: 0.029 / 0.18; at 512x512 (half-resolution far parts) 0.046 / 0.30
    # with it at the gathered pixels, 0.038 / 0.28 at full resolution. With 3 (the default): 0.024 / 0.14
    # and 0.032 / 0.25; with the later samples' blur symmetric at creases: 0.016 / 0.091 and 0.021 / 0.13.
    ({"width": 256, "height": 256, "method": "rsm", "indirect_scale": 1, "interleave": 4}, (0.020, 0.12)),
    ({"width": 512, "height": 512}, (0.026, 0.17)),
])
def test_the_interleaved_gather_is_close_to_the_full_one_at_creases(renderer, request_fields, bounds):
    default, full, _ = default_and_full(renderer, request_fields)
    figures = compare(default, full)
    print(f"\nreconstruction {request_fields}: {figures}")
    assert figures["rmse"] < bounds[0] and figures["p999_block"] < bounds[1]


def test_the_ceiling_beside_the_back_wall_converges_to_the_full_gather(renderer):
    """Beside a crease the blur's same-surface neighbours lie on one side; averaged over the samples, a
    window leaning to that side brightened the six ceiling rows before the back wall by 6.1% (up to 19%
    in a row: the light there falls 5% a row toward the wall). The later samples' windows stay centred
    at creases (renderer/passes/blur.py: symmetric_window). Measured on llvmpipe: +1.9%."""
    default, full, normal = default_and_full(renderer, {"width": 512, "height": 512})
    default, full = (image.astype(np.float64).mean(axis=2) for image in (default, full))
    ceiling, back_wall = normal[..., 1] < -0.9, normal[..., 2] < -0.9  # both facing the eye
    rows = []
    for column in range(200, 312, 4):  # the middle of the back wall's top edge
        edge = np.flatnonzero(ceiling[:-1, column] & back_wall[1:, column])
        assert len(edge) == 1, f"column {column}: one ceiling-to-wall step"
        rows += [(row, column) for row in range(edge[0] - 5, edge[0] + 1)]
    rows_at, columns_at = np.array(rows).T
    bias = (default[rows_at, columns_at] - full[rows_at, columns_at]).mean() / full[rows_at, columns_at].mean()
    print(f"\nceiling beside the back wall: {bias:+.2%} against the full gather")
    assert abs(bias) < 0.03


@pytest.mark.parametrize("layout", [
    {},  # k = 4 at full resolution: the near field at every pixel, added after the upsampling
    {"interleave": 4, "indirect_scale": 2},
    # k > 4: at the gathered pixels, added by the blur. 256x256: at 128x128 R_i (32 pixels) is a quarter of
    # the image and the blur's windows clipped at its border make the split 1.4% brighter (before too).
    {"interleave": 8, "indirect_scale": 2, "width": 256, "height": 256},
])
def test_near_field_zero_is_the_plain_interleaved_gather_and_keeps_the_energy(renderer, layout):
    """`near_field: 0` turns the split off (what stream previews use); the split moves light between the
    gather and the near field, never adds or loses it, wherever the near field is drawn."""
    base = {"width": 128, "height": 128, "vpl_count": 256, "method": "rsm", "view": "indirect", **layout}
    split = renderer.render(parse_request(base)).linear.astype(np.float64)
    plain = renderer.render(parse_request({**base, "near_field": 0})).linear.astype(np.float64)
    assert not np.array_equal(split, plain)
    assert split.mean() == pytest.approx(plain.mean(), rel=0.01)
