"""The page shows what its frame is (headless Chromium against a real server of its own, which the last
test stops and starts again): the contrast stretch follows its checkbox at once and keeps an ISM
atlas's red holes red, a slow frame's Cancel says where it held the accumulation and offers Resume,
and controls changed while the stream is away apply when it is back, while nothing of the closed stream
shows as running."""

from __future__ import annotations

import pytest
from conftest import LiveServer
from test_browser import CHROMIUM, canvas_pixels, chromium_page, wait_for_stats

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")

SETTINGS = {"stream_width": "256", "stream_height": "256", "stream_vpl_count": "64", "max_samples": "256",
            "fit_max_side": "256"}


@pytest.fixture(scope="module")
def server():
    server = LiveServer(**SETTINGS)
    yield server
    server.stop()


@pytest.fixture(scope="module")
def page(server):
    with chromium_page(server.url) as page:
        yield page


def set_range(page, selector: str, value: float) -> None:
    page.eval_on_selector(selector, f"e => {{ e.value = '{value}'; e.dispatchEvent(new Event('input')); }}")


def marker_red(pixels: list[int]) -> int:
    """Pixels of the atlas views' marker colour, pure red (holes and empty tiles)."""
    return sum(1 for i in range(0, len(pixels), 4) if pixels[i] > 60 and pixels[i + 1] == 0 and pixels[i + 2] == 0)


def test_the_stretch_follows_its_checkbox_at_once_and_keeps_the_atlas_holes_red(page):
    set_range(page, "#max_samples", 0)  # one sample: a still view that sends no more frames
    page.select_option("#viewmode", "ism.raw")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.view === 'ism.raw' && s.samples >= s.max_samples")
    page.wait_for_function("document.getElementById('view').dataset.format === '2'")  # PNG
    page.wait_for_timeout(500)
    stretched = canvas_pixels(page)
    assert page.is_checked("#stretch")
    page.click("#stretch")
    page.wait_for_timeout(500)  # no new frame comes: the last one is drawn again
    plain = canvas_pixels(page)
    assert page.evaluate("window.ism.lastStats.frame_id") == stats["frame_id"]
    assert plain != stretched, "unticking the box redraws the frame unstretched"
    reds = marker_red(plain)
    assert reds > 0.01 * len(plain) / 4, "the atlas has holes or empty tiles here"
    assert marker_red(stretched) == reds, "the stretch leaves the marker colour as it is (it was black)"
    page.click("#stretch")
    page.wait_for_timeout(500)
    assert canvas_pixels(page) == stretched
    page.select_option("#viewmode", "final")
    set_range(page, "#max_samples", 6)
    wait_for_stats(page, "s => !s.preview && s.settings.view === 'final' && s.max_samples === 64")


def test_a_slow_frames_cancel_says_where_the_accumulation_stopped_and_resume_goes_on(page):
    set_range(page, "#max_samples", 8)  # 256 samples: seconds of accumulation to interrupt
    before = wait_for_stats(page, "s => !s.preview && s.max_samples === 256 && s.samples >= 2 && s.samples < 256")
    page.evaluate("window.ism.socket.send(JSON.stringify({vpl_count: 4096, width: 1024, height: 1024}))")
    page.wait_for_function("!document.getElementById('busy').hidden", timeout=20000)
    page.click("#cancel")
    page.wait_for_function("document.getElementById('progress_text').textContent.startsWith('stopped at')",
                           timeout=30000)
    assert page.is_visible("#progress_resume") and page.is_hidden("#progress_stop")
    held = page.evaluate("window.ism.lastStats")
    assert held["settings"]["vpl_count"] == before["settings"]["vpl_count"] and held["samples"] < held["max_samples"]
    page.click("#progress_resume")
    wait_for_stats(page, f"s => !s.preview && s.samples > {held['samples']}")

    # The same after a drag: its previews were the last frames shown, the held view is the one before.
    for _ in range(3):
        page.evaluate("window.ism.socket.send(JSON.stringify({orbit: [0.02, 0], interactive: true}))")
        page.wait_for_timeout(100)
    wait_for_stats(page, "s => s.preview")
    page.evaluate("window.ism.socket.send(JSON.stringify({interactive: false, vpl_count: 4096, width: 1024,"
                  " height: 1024}))")
    page.wait_for_function("!document.getElementById('busy').hidden", timeout=20000)
    page.click("#cancel")
    page.wait_for_function("document.getElementById('progress_text').textContent.startsWith('stopped at')",
                           timeout=30000)
    assert page.is_visible("#progress_resume")
    assert page.evaluate("window.ism.lastStats.preview"), "the last frame shown was the drag's preview"
    assert page.inner_text("#progress_text").endswith("/ 256 samples")


def test_controls_changed_while_the_stream_is_away_apply_when_it_is_back(page, server):
    page.evaluate("window.ism.socket.send(JSON.stringify({cancel: true}))")  # the held view of the last test
    page.click("#progress_resume")
    wait_for_stats(page, "s => !s.preview && s.samples < s.max_samples")  # accumulating: Stop is offered
    # A measurement runs on the stream and ends with it: one that cannot come from the disk cache or end
    # before the stop (a seed of its own, 4096 spp).
    page.evaluate("window.ism.socket.send(JSON.stringify({seed: 4242, reference_spp: 4096}))")
    wait_for_stats(page, "s => !s.preview && s.settings.seed === 4242 && s.settings.reference_spp === 4096")
    page.click("#reference")
    page.wait_for_selector("#job_reference", state="attached", timeout=20000)
    server.stop()
    page.wait_for_function("!document.getElementById('reconnecting').hidden", timeout=30000)
    # Nothing of the closed stream goes on as if running: no clock, no estimate, no "rendering…" (they
    # ticked on while away), the measurement's row ended saying why, its button free again.
    page.wait_for_timeout(1500)
    assert page.is_hidden("#progress") and page.is_hidden("#busy")
    assert page.query_selector("#job_reference") is None and page.is_enabled("#reference")
    assert "stream closed" in page.text_content("#error_text")
    set_range(page, "#exposure", 2)
    page.select_option("#viewmode", "direct")
    if page.is_visible("#progress_stop"):
        page.click("#progress_stop")  # of the old stream's view: it must not stop (or wipe) the new one
    again = LiveServer(port=server.port, **SETTINGS)
    try:
        stats = wait_for_stats(page, "s => !s.preview && s.settings.view === 'direct' && s.settings.exposure === 2",
                               timeout_ms=60000)
        assert page.eval_on_selector("#viewmode", "e => e.value") == "direct"
        assert float(page.eval_on_selector("#exposure", "e => e.value")) == 2
        assert "exposure=2" in page.evaluate("location.hash") and stats["frame_id"] >= 0
        # A scene chosen while away: the new scene, with the view's other settings as a switch keeps them.
        again.stop()
        page.wait_for_function("!document.getElementById('reconnecting').hidden", timeout=30000)
        page.select_option("#scene", "cornell/CornellBox-Original.obj")
        again = LiveServer(port=server.port, **SETTINGS)
        stats = wait_for_stats(page, "s => !s.preview && s.settings.scene === 'cornell/CornellBox-Original.obj'",
                               timeout_ms=60000)
        assert stats["settings"]["view"] == "direct" and stats["settings"]["max_samples"] == 256, stats["settings"]
    finally:
        again.stop()
