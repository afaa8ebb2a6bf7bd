"""An ISM atlas view of one tile (``ism_tile``) is exactly that tile of the whole atlas, enlarged texel by
texel, numbered as the page's tile index numbers them (row by row from the atlas' bottom left)."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.request import RequestError, parse_request

ATLAS = {"vpl_count": 16, "view": "ism.filled", "point_count": 20_000}  # 4 x 4 tiles of 64 texels


def test_one_tile_is_its_crop_of_the_whole_atlas(renderer):
    whole = renderer.render(parse_request({**ATLAS, "width": 256, "height": 256}), read_linear=True).linear
    for tile in (0, 6, 15):
        one = renderer.render(parse_request({**ATLAS, "width": 64, "height": 64, "ism_tile": tile}),
                              read_linear=True).linear
        column, row = tile % 4, tile // 4
        top = 256 - (row + 1) * 64  # the linear image's row 0 is the top; the atlas' row 0 its bottom
        crop = whole[top:top + 64, column * 64:(column + 1) * 64]
        assert np.array_equal(one, crop), tile
    # Enlarged: each texel of the tile covers 4 x 4 pixels, never blended with its neighbours.
    big = renderer.render(parse_request({**ATLAS, "width": 256, "height": 256, "ism_tile": 6}),
                          read_linear=True).linear
    assert np.array_equal(big[::4, ::4], big[3::4, 3::4])


def test_a_tile_beyond_the_atlas_is_refused_naming_the_field():
    with pytest.raises(RequestError, match="ism_tile"):
        parse_request({**ATLAS, "ism_tile": 16})
    assert parse_request({**ATLAS, "bounces": 2, "ism_tile": 31}).ism_tile == 31


def test_a_tile_outside_an_atlas_view_is_refused_and_the_ir_atlas_has_tiles_too():
    with pytest.raises(RequestError, match="ism_tile.*not of final"):
        parse_request({**ATLAS, "view": "final", "ism_tile": 3})
    assert parse_request({**ATLAS, "method": "ir", "view": "ir.depth", "ism_tile": 3}).ism_tile == 3
    assert parse_request({**ATLAS, "view": "final"}).ism_tile == -1
