"""The ISM atlas views in the page: a tile index over the whole atlas, a click zooms to one tile (the
request's ``ism_tile``) and a second click goes back (headless Chromium against a real server)."""

from __future__ import annotations

import pytest
from test_browser import CHROMIUM, page, server_url, wait_for_stats  # noqa: F401 (fixtures)

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")


def marks_pixels(page) -> int:  # noqa: F811
    """Pixels drawn on the marks canvas (the grid, the labels)."""
    return page.evaluate("""() => {
        const c = document.getElementById('marks');
        const data = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 3; i < data.length; i += 4) n += data[i] > 0;
        return n;
    }""")


def click_at(page, x: float, y: float) -> None:  # noqa: F811
    box = page.locator("#view").bounding_box()
    page.mouse.click(box["x"] + x * box["width"], box["y"] + y * box["height"])


def test_a_click_on_an_atlas_tile_zooms_to_it_and_back(page):  # noqa: F811
    page.select_option("#viewmode", "ism.filled")
    stats = wait_for_stats(page, "s => s.settings.view === 'ism.filled' && !s.preview")
    assert stats["ism_tile"] == -1 and marks_pixels(page) > 0  # the grid and the indices
    tiles = stats["vpl_count"] * stats["bounces"]
    columns = int((tiles - 1) ** 0.5) + 1
    rows = -(-tiles // columns)
    # The tile in the second column of the bottom row, under the accumulation's progress line: the
    # line lets the click through to the frame.
    row = 0
    tile = row * columns + 1
    click_at(page, 1.5 / columns, 1 - (row + 0.5) / rows)
    stats = wait_for_stats(page, f"s => s.ism_tile === {tile} && !s.preview")
    assert stats["settings"]["ism_tile"] == tile and stats["width"] == stats["settings"]["width"]
    # Another view while zoomed: its frames show no tile (REST would refuse one with that view), the
    # page's REST requests leave it out, and the atlas comes back zoomed.
    page.select_option("#viewmode", "final")
    stats = wait_for_stats(page, "s => s.settings.view === 'final' && !s.preview")
    assert stats["ism_tile"] == -1 and stats["settings"]["ism_tile"] == tile
    rest = page.evaluate("async () => (await import('/static/js/api.js')).currentRequest()")
    assert rest["view"] == "final" and "ism_tile" not in rest
    page.select_option("#viewmode", "ism.filled")
    wait_for_stats(page, f"s => s.settings.view === 'ism.filled' && s.ism_tile === {tile} && !s.preview")
    assert page.evaluate("async () => (await import('/static/js/api.js')).currentRequest()")["ism_tile"] == tile
    click_at(page, 0.5, 0.5)
    wait_for_stats(page, "s => s.ism_tile === -1 && !s.preview")
    page.select_option("#viewmode", "final")
    wait_for_stats(page, "s => s.settings.view === 'final' && !s.preview")
