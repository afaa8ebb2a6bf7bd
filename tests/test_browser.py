"""The real page in headless Chromium (Debian's package, driven by Playwright) against a real server."""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import LiveServer

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SCREENSHOT = Path(__file__).resolve().parent.parent / "docs" / "screenshot.png"
LAUNCH_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync"]

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")


@pytest.fixture(scope="module")
def server_url():
    server = LiveServer(stream_width="256", stream_height="256", stream_vpl_count="64", max_samples="8",
                        fit_max_side="256")
    yield server.url
    server.stop()


@contextlib.contextmanager
def chromium_page(url: str):
    """A desktop-sized page of a fresh headless Chromium at `url` (launch() gives it a temporary profile)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
        page = browser.new_page(viewport={"width": 1100, "height": 900})
        page.goto(url)
        yield page
        browser.close()


@pytest.fixture(scope="module")
def page(server_url):
    with chromium_page(server_url) as page:
        yield page


PHONE = {"viewport": {"width": 390, "height": 844}, "has_touch": True, "is_mobile": True}


@contextlib.contextmanager
def another_page(page, url: str, **options):
    """A page of its own browser context (viewport, touch), at `url`; closed after."""
    context = page.context.browser.new_context(**options)
    try:
        other = context.new_page()
        other.goto(url)
        yield other
    finally:
        context.close()


def frames(page) -> int:
    return int(page.eval_on_selector("#view", "c => Number(c.dataset.frames || 0)"))


def wait_for_frames(page, more_than: int, timeout_ms: int = 30000) -> None:
    page.wait_for_function(f"Number(document.getElementById('view').dataset.frames || 0) > {more_than}",
                           timeout=timeout_ms)


def canvas_pixels(page) -> list[int]:
    return page.evaluate("""() => {
        const c = document.getElementById('view');
        return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data);
    }""")


def wait_for_stats(page, predicate: str, timeout_ms: int = 30000) -> dict:
    try:
        page.wait_for_function(f"window.ism.lastStats && ({predicate})(window.ism.lastStats)", timeout=timeout_ms)
    except Exception as exc:  # say what the page last had, not only that the wait ran out
        last = page.evaluate("JSON.stringify(window.ism.lastStats)")
        raise AssertionError(f"no frame matched {predicate} in {timeout_ms} ms; the last frame's stats: "
                             f"{last}") from exc
    return page.evaluate("window.ism.lastStats")


def test_page_loads_and_frames_arrive_on_the_canvas(page):
    wait_for_frames(page, 0)
    stats = wait_for_stats(page, "s => !s.preview")
    assert stats["passes"]["indirect"] is not None or "indirect" in stats["passes"]
    pixels = canvas_pixels(page)
    assert max(pixels) > 100, "the canvas shows a lit image"
    assert page.locator("#scene option").count() >= 1
    assert "fps" in page.inner_text("#fps")
    assert "Cornell" in page.inner_text("#credits")



def test_the_page_loads_and_runs_without_a_console_error(page, server_url):
    # A module that fails to import, a bad selector or a thrown handler shows only in the console.
    context = page.context.browser.new_context(viewport={"width": 1100, "height": 900})
    fresh = context.new_page()
    errors: list[str] = []
    # Warnings too: Chromium warns of a canvas read back without willReadFrequently (the contrast stretch).
    fresh.on("console", lambda message: errors.append(message.text) if message.type in ("error", "warning") else None)
    fresh.on("pageerror", lambda error: errors.append(f"uncaught: {error}"))
    try:
        fresh.goto(server_url)
        wait_for_stats(fresh, "s => !s.preview")
        box = fresh.locator("#view").bounding_box()
        fresh.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        fresh.mouse.down()
        fresh.mouse.move(box["x"] + box["width"] / 2 + 30, box["y"] + box["height"] / 2, steps=3)
        fresh.mouse.up()
        fresh.mouse.wheel(0, 100)
        fresh.select_option("#viewmode", "direct")
        fresh.eval_on_selector("#intensity", "e => { e.value = Number(e.value) - 0.5; "
                                             "e.dispatchEvent(new Event('input')); }")
        fresh.press("#view", "ArrowLeft")
        wait_for_stats(fresh, "s => !s.preview && s.settings.view === 'direct'")
        fresh.select_option("#viewmode", "gbuffer.normal")  # still frames of a buffer view are stretched
        wait_for_stats(fresh, "s => !s.preview && s.settings.view === 'gbuffer.normal' && s.samples >= 2")
        fresh.wait_for_timeout(300)
        assert errors == []
    finally:
        context.close()

def test_moving_the_vpl_slider_changes_the_image_and_the_stats(page):
    wait_for_stats(page, "s => !s.preview")
    before = canvas_pixels(page)
    page.eval_on_selector("#vpl_count", "e => { e.value = 2; e.dispatchEvent(new Event('input')); }")
    stats = wait_for_stats(page, "s => s.settings.vpl_count === 4 && !s.preview")
    assert stats["vpl_count"] == 4, "the frame was rendered with the slider's VPL count"
    page.wait_for_timeout(200)
    after = canvas_pixels(page)
    assert sum(abs(a - b) for a, b in zip(before, after, strict=True)) > 0.002 * 255 * len(before)


def test_a_debug_view_shows(page):
    page.select_option("#viewmode", "gbuffer.normal")
    stats = wait_for_stats(page, "s => s.settings.view === 'gbuffer.normal' && !s.preview")
    assert not {"rsm", "vpl", "ism_splat", "indirect"} & set(stats["ran"]), "a G-buffer view runs no GI pass"
    page.wait_for_timeout(200)
    pixels = canvas_pixels(page)
    # Normals map to bright pastel colours: most of the frame is far from black.
    bright = sum(1 for i in range(0, len(pixels), 4) if pixels[i] + pixels[i + 1] + pixels[i + 2] > 200)
    assert bright > 0.5 * len(pixels) / 4
    page.select_option("#viewmode", "final")
    wait_for_stats(page, "s => s.settings.view === 'final' && !s.preview")


def test_dragging_orbits_the_camera_with_preview_frames_then_refines(page):
    wait_for_stats(page, "s => !s.preview")
    start = page.evaluate("window.ism.lastStats.settings.camera.position")
    first_new = page.evaluate("window.ism.lastStats.frame_id") + 1
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    for step in range(12):
        page.mouse.move(box["x"] + box["width"] / 2 + 8 * (step + 1), box["y"] + box["height"] / 2)
        page.wait_for_timeout(50)
    # Preview frames (reduced size, moved camera) arrive while the button is still down.
    page.wait_for_function(f"window.ism.recentStats.filter(s => s.frame_id >= {first_new} && s.preview).length >= 2",
                           timeout=30000)
    previews = page.evaluate(f"window.ism.recentStats.filter(s => s.frame_id >= {first_new} && s.preview)")
    page.mouse.up()
    preview = previews[-1]
    assert preview["width"] < preview["settings"]["width"] and preview["settings"]["camera"]["position"] != start
    # Orbiting reuses the light passes: after the first preview, previews rerun the G-buffer and the
    # gather, not the shadow map, the RSM or the ISMs.
    for later in previews[1:]:
        assert "gbuffer" in later["ran"] and not {"shadow", "rsm", "ism_splat"} & set(later["ran"]), later["ran"]
    stats = wait_for_stats(page, f"s => !s.preview && s.frame_id > {preview['frame_id']}")
    assert stats["settings"]["camera"]["position"] != start
    assert stats["width"] == stats["settings"]["width"]


def test_a_still_view_shows_its_accumulation_progress(page):
    page.eval_on_selector("#max_samples", "e => { e.value = 3; e.dispatchEvent(new Event('input')); }")
    stats = wait_for_stats(page, "s => s.max_samples === 8 && s.samples === 8")
    assert stats["max_samples"] == 8
    assert page.is_visible("#progress") and page.inner_text("#progress_text") == "8 / 8 samples"


def test_compare_mode_draws_a_second_method_behind_a_draggable_split(page):
    method = page.eval_on_selector("#method", "e => e.value")  # no comparing a method with itself
    assert page.eval_on_selector(f"#compare_mode option[value='{method}']", "o => o.disabled")
    assert not page.eval_on_selector("#compare_mode option[value='rsm']", "o => o.disabled")
    page.select_option("#compare_mode", "rsm")
    page.wait_for_function("window.ism.compare && window.ism.compare.lastStats && "
                           "window.ism.compare.lastStats.settings.method === 'rsm'", timeout=30000)
    compared = page.evaluate("window.ism.compare.lastStats")
    assert int(page.eval_on_selector("#compare", "c => Number(c.dataset.frames)")) > 0
    assert compared["settings"]["method"] == "rsm" and "ism_splat" not in compared["ran"]
    assert page.is_visible("#split")
    box = page.locator("#split").bounding_box()
    stage = page.locator("#view").bounding_box()
    assert box["width"] >= 16  # a press 6 px beside the line takes the split, not the camera
    page.mouse.move(box["x"] + box["width"] / 2 - 6, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(stage["x"] + 0.25 * stage["width"], box["y"] + box["height"] / 2, steps=4)
    page.mouse.up()
    clip = page.eval_on_selector("#compare", "c => c.style.clipPath")
    assert clip.startswith("inset(0") and abs(float(clip.split()[3].rstrip("%)")) - 25) < 3, clip
    page.select_option("#compare_mode", "")
    assert not page.is_visible("#compare")


@pytest.mark.skipif(importlib.util.find_spec("mitsuba") is None, reason="Mitsuba 3 is not installed")
def test_measuring_against_the_reference_shows_the_error_and_the_error_view(page):
    wait_for_stats(page, "s => !s.preview")  # the stream is open (run alone, this test is the first)
    page.evaluate("window.ism.socket.send(JSON.stringify({reference_spp: 16}))")  # a quick reference
    assert not page.is_visible("#errorbar")  # (metrics may show already: references stay cached on disk)
    page.click("#reference")
    stats = wait_for_stats(page, "s => s.metrics !== null && s.metrics !== undefined", timeout_ms=120000)
    assert 0 < stats["metrics"]["rel_rmse4"] < 1.0
    assert page.is_visible("#metrics") and "rel RMSE" in page.inner_text("#metrics")
    page.select_option("#compare_mode", "error")
    page.wait_for_function("document.getElementById('compare').dataset.errorView === '1'", timeout=120000)
    assert page.is_visible("#errorbar")
    page.select_option("#compare_mode", "")
    assert not page.is_visible("#errorbar")
    # A view moved off the measured one has no reference: the overlay says so in this scene, not in
    # another (the hint used to stay in every later view of every scene).
    send_controls(page, "{orbit: [5, 0], interactive: false}")
    wait_for_stats(page, "s => !s.preview && !s.metrics")
    page.wait_for_function("!document.getElementById('metrics').hidden && "
                           "document.getElementById('metrics').textContent.includes('measure again')")
    page.select_option("#scene", "cornell/CornellBox-Original.obj")
    wait_for_stats(page, "s => s.settings.scene === 'cornell/CornellBox-Original.obj' && !s.preview", timeout_ms=60000)
    assert page.is_hidden("#metrics")
    page.select_option("#scene", "cornell_box")
    wait_for_stats(page, "s => s.settings.scene === 'cornell_box' && !s.preview", timeout_ms=60000)


@pytest.mark.skipif(importlib.util.find_spec("mitsuba") is None, reason="Mitsuba 3 is not installed")
def test_an_error_view_of_an_unmeasured_view_brings_its_numbers_and_its_bar_lies_clear_of_the_jobs(page):
    x = 0.27 + random.random() * 0.01  # a view no earlier run left a reference of (they stay cached on disk)
    wait_for_stats(page, "s => !s.preview")
    camera = f"{{position: [{x}, 0.27, -0.8]}}"
    send_controls(page, f"{{reference_spp: 16, exposure: 0.37, max_samples: 64, camera: {camera}}}")
    wait_for_stats(page, "s => !s.preview && s.settings.exposure === 0.37 && !s.metrics", timeout_ms=60000)
    page.select_option("#compare_mode", "error")
    page.wait_for_function("document.getElementById('compare').dataset.errorView === '1'", timeout=120000)
    # The stream measures the view against the reference the error view just made: numbers, not "no reference".
    page.wait_for_function("document.getElementById('metrics').textContent.includes('rel RMSE')", timeout=30000)
    # The colour bar is the job stack's last row: nothing (the accumulation's progress and its Stop) under it.
    send_controls(page, f"{{camera: {{position: [{x + 0.001}, 0.27, -0.8]}}}}")
    page.wait_for_function("!document.getElementById('progress').hidden", timeout=30000)
    bar, progress = page.locator("#errorbar").bounding_box(), page.locator("#progress").bounding_box()
    assert bar["y"] >= progress["y"] + progress["height"] - 0.5, (bar, progress)  # a row of its own, below
    assert page.locator("#errorbar i").bounding_box()["width"] >= 60  # its colour scale is there to read
    label = page.locator("#label_compare").bounding_box()
    assert label["y"] + label["height"] <= progress["y"] + 0.5, (label, progress)  # the halves' labels above
    assert page.evaluate("getComputedStyle(document.getElementById('fps')).pointerEvents") == "auto"  # its title
    page.select_option("#compare_mode", "")
    send_controls(page, "{exposure: 0, max_samples: 8}")


def test_lights_can_be_added_retyped_dragged_and_removed(page):
    wait_for_stats(page, "s => !s.preview")
    page.click("#light_add")
    stats = wait_for_stats(page, "s => s.settings.lights.length === 2")
    assert stats["settings"]["light_index"] == 1 and stats["settings"]["lights"][1]["type"] == "point"
    added = stats["settings"]["lights"][1]
    page.wait_for_function("document.getElementById('light_select').options.length === 2")
    assert page.eval_on_selector("#light_type", "e => e.value") == "point"
    assert not page.is_visible("#cutoff")  # a point light has no cone
    page.select_option("#light_type", "directional")
    stats = wait_for_stats(page, "s => s.settings.lights[1].type === 'directional'")
    assert page.inner_text("#intensity_label").startswith("Irradiance")
    # The sun's slider keeps its colour and sends only its own field: the spot stays as it was.
    page.eval_on_selector("#intensity", "e => { e.value = 0.5; e.dispatchEvent(new Event('input')); }")
    stats = wait_for_stats(page, "s => Math.abs(s.settings.lights[1].irradiance[0] - 3.16) < 0.01")
    assert stats["settings"]["lights"][0] == page.evaluate("window.ism.recentStats[0].settings.lights[0]")
    # "Drag moves: the selected light" turns the sun with a plain drag.
    page.select_option("#drag_mode", "light")
    before = stats["settings"]["lights"][1]["direction"]
    page.evaluate("window.scrollTo(0, 0)")
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] / 2 + 40, box["y"] + box["height"] / 2, steps=5)
    page.mouse.up()
    wait_for_stats(page, f"s => !s.preview && s.settings.lights[1].direction[0] !== {before[0]}")
    page.select_option("#drag_mode", "orbit")
    # Retyped back, the light is where it was as a point light and as bright, not the scene's default.
    turned = page.evaluate("window.ism.lastStats.settings.lights[1]")
    page.select_option("#light_type", "point")
    point = wait_for_stats(page, "s => !s.preview && s.settings.lights[1].type === 'point'")
    point = point["settings"]["lights"][1]
    assert point == added, (point, added)
    page.select_option("#light_type", "directional")
    sun = wait_for_stats(page, "s => !s.preview && s.settings.lights[1].type === 'directional'")
    sun = sun["settings"]["lights"][1]
    assert sun == turned, (sun, turned)
    page.click("#light_remove")
    stats = wait_for_stats(page, "s => s.settings.lights.length === 1")
    assert stats["settings"]["lights"][0]["type"] == "spot"


def test_every_buffer_view_has_a_legend_and_the_shadow_map_is_visible(page):
    page.select_option("#viewmode", "shadow.depth")
    wait_for_stats(page, "s => s.settings.view === 'shadow.depth' && !s.preview")
    assert "distance from the light" in page.inner_text("#legend")
    page.wait_for_timeout(300)
    pixels = canvas_pixels(page)
    assert sum(pixels[0::4]) / (len(pixels) / 4) > 40  # not the near-black NDC depth of before
    views = page.eval_on_selector_all("#viewmode option", "options => options.map(o => o.value)")
    legends = page.evaluate("Object.keys(LEGENDS)")
    assert set(views) <= set(legends)
    page.select_option("#viewmode", "final")
    wait_for_stats(page, "s => s.settings.view === 'final'")


def test_the_bounces_selector_adds_generations_of_vpls(page):
    page.select_option("#bounces", "2")
    stats = wait_for_stats(page, "s => s.settings.bounces === 2 && !s.preview")
    assert "bounce" in stats["ran"]
    page.select_option("#bounces", "1")
    wait_for_stats(page, "s => s.settings.bounces === 1")


def test_an_object_is_dragged_along_the_floor_and_turned(page):
    page.wait_for_function("document.getElementById('object_select').options.length >= 8")  # and "none"
    page.evaluate("window.ism.socket.send(JSON.stringify({scene: 'cornell_box'}))")  # the scene's own view
    wait_for_stats(page, "s => !s.preview && s.settings.camera.position[2] === -0.8")
    # The tall block is selected; a drag that starts on the short block moves the short block.
    page.select_option("#object_select", "tall_block")
    wait_for_stats(page, "s => s.settings.object === 'tall_block'")
    page.select_option("#drag_mode", "object")
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.65, box["y"] + box["height"] * 0.8)  # on the short block
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.65 + 30, box["y"] + box["height"] * 0.8, steps=5)
    page.mouse.up()
    stats = wait_for_stats(page, "s => s.settings.objects.short_block && !s.preview")
    assert "tall_block" not in stats["settings"]["objects"] and stats["settings"]["object"] == "short_block"
    assert page.eval_on_selector("#object_select", "e => e.value") == "short_block"
    assert stats["outline"] and len(stats["outline"]) == 8, "the selected object's box, for the page to draw"
    translate = stats["settings"]["objects"]["short_block"]["translate"]
    assert translate[0] != 0 and translate[1] == 0  # along the floor: no height change
    page.eval_on_selector("#object_turn", "e => { e.value = 45; e.dispatchEvent(new Event('input')); }")
    stats = wait_for_stats(page, "s => s.settings.objects.short_block.rotate_deg && "
                                 "s.settings.objects.short_block.rotate_deg[1] === 45")
    assert stats["settings"]["objects"]["short_block"]["translate"] == translate  # the move is kept
    page.click("#object_reset")
    wait_for_stats(page, "s => Object.keys(s.settings.objects.short_block || {}).length === 0")
    page.select_option("#drag_mode", "orbit")
    # A click (no drag) picks the object under it: the tall block in the middle, the ceiling above
    # (from the scene's own camera: choosing the scene again resets the view).
    page.evaluate("window.ism.socket.send(JSON.stringify({scene: 'cornell_box'}))")
    wait_for_stats(page, "s => !s.preview && s.settings.camera.position[2] === -0.8")
    page.evaluate("window.scrollTo(0, 0)")  # the panel's selects scroll the page
    box = page.locator("#view").bounding_box()
    for fraction, expected in ((0.5, "tall_block"), (0.1, "ceiling")):
        page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] * fraction)
        page.wait_for_function(f"window.ism.picked === '{expected}'", timeout=30000)
        assert page.eval_on_selector("#object_select", "e => e.value") == expected


@pytest.mark.skipif(not os.environ.get("ISM_WRITE_SCREENSHOT"),
                    reason="writes docs/screenshot.png only when asked: ISM_WRITE_SCREENSHOT=1")
def test_readme_screenshot(page):
    """The README's screenshot of the page (ISM_WRITE_SCREENSHOT=1, or scripts/screenshot.sh)."""
    page.evaluate("window.ism.socket.send(JSON.stringify({scene: 'cornell_box'}))")
    page.eval_on_selector("#vpl_count", "e => { e.value = 8; e.dispatchEvent(new Event('input')); }")
    wait_for_stats(page, "s => s.vpl_count === 256 && !s.preview && s.samples === s.max_samples")
    page.wait_for_timeout(300)
    SCREENSHOT.parent.mkdir(exist_ok=True)
    page.screenshot(path=str(SCREENSHOT))
    assert SCREENSHOT.stat().st_size > 10_000


def test_the_screenshot_is_a_lossless_png_of_the_view_from_rest(page):
    page.evaluate("window.scrollTo(0, 0)")
    stats = wait_for_stats(page, "s => !s.preview")
    with page.expect_download() as download:
        page.click("#screenshot")
    path = download.value.path()
    from PIL import Image

    image = Image.open(path)
    assert image.format == "PNG" and image.size == (stats["settings"]["width"], stats["settings"]["height"])
    assert page.evaluate("window.ism.lastScreenshot.type") == "image/png"


def test_keys_reset_the_view_toggle_the_overlay_and_the_help(page):
    page.evaluate("window.scrollTo(0, 0)")
    page.click("#view", position={"x": 5, "y": 5})  # focus the page (a click: picks, moves nothing)
    start = wait_for_stats(page, "s => !s.preview")["settings"]["camera"]["position"]
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    wait_for_stats(page, f"s => s.settings.camera.position[0] !== {start[0]}")
    page.keyboard.press("r")
    wait_for_stats(page, f"s => Math.abs(s.settings.camera.position[0] - {start[0]}) < 1e-9 && !s.preview")
    marked = """() => { const m = document.getElementById('marks'); if (!m.width) return 0;
        const d = m.getContext('2d').getImageData(0, 0, m.width, m.height).data; let n = 0;
        for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++; return n; }"""
    assert page.evaluate(marked) > 0, "the light's mark"
    page.keyboard.press("o")
    assert not page.is_visible("#overlay")
    page.keyboard.press("ArrowLeft")  # frames while the marks are hidden draw into a 0 x 0 canvas ...
    wait_for_stats(page, f"s => s.settings.camera.position[0] !== {start[0]} && !s.preview "
                         "&& s.samples >= s.max_samples", timeout_ms=60000)  # ... up to the last one
    page.keyboard.press("o")
    assert page.is_visible("#overlay")
    page.wait_for_function(f"({marked})() > 0", timeout=5000)  # drawn again without a frame
    page.keyboard.press("r")
    wait_for_stats(page, f"s => Math.abs(s.settings.camera.position[0] - {start[0]}) < 1e-9 && !s.preview")
    page.keyboard.press("h")
    assert page.is_visible("#help") and "Keys" in page.inner_text("#help")
    assert "imperfect shadow map" in page.inner_text("#help_intro")  # says what the frame shows
    page.keyboard.press("h")
    assert not page.is_visible("#help")
    # Escape and the close button close it; while it shows, the frame under it still takes clicks.
    page.keyboard.press("h")
    page.keyboard.press("Escape")
    assert not page.is_visible("#help")
    page.click("#help_toggle")
    box = page.locator("#view").bounding_box()
    picks = page.evaluate("window.ism.client.sent")
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)  # under the help
    page.wait_for_function(f"window.ism.client.sent > {picks}")
    page.click("#help_close")
    assert not page.is_visible("#help")
    # In a short window the help is cut off: there it takes the wheel and scrolls, the camera stays.
    with another_page(page, page.url, viewport={"width": 1000, "height": 560}) as short:
        wait_for_frames(short, 0)
        short.keyboard.press("h")
        short.wait_for_function("document.getElementById('help').classList.contains('scrolls')", timeout=5000)
        camera = short.evaluate("JSON.stringify(window.ism.lastStats.settings.camera)")
        help_box = short.locator("#help").bounding_box()
        short.mouse.move(help_box["x"] + help_box["width"] / 2, help_box["y"] + help_box["height"] / 2)
        short.mouse.wheel(0, 300)
        short.wait_for_function("document.getElementById('help').scrollTop > 0", timeout=5000)
        short.wait_for_timeout(300)
        assert short.evaluate("JSON.stringify(window.ism.lastStats.settings.camera)") == camera
    # The GI toggle shows the direct light alone, and back.
    page.keyboard.press("g")
    wait_for_stats(page, "s => s.settings.view === 'direct'")
    page.keyboard.press("g")
    wait_for_stats(page, "s => s.settings.view === 'final'")
    stats = page.evaluate("window.ism.lastStats")
    assert stats["fps"] > 0 and stats["bytes"] > 0


def test_a_phone_sized_page_fits_and_the_canvas_takes_touch(page, server_url):
    with another_page(page, server_url, **PHONE) as phone:
        wait_for_frames(phone, 0)
        box = phone.locator("#view").bounding_box()
        assert box["width"] >= 350  # the frame takes the phone's width, the panel goes below it
        panel = phone.locator(".panel").bounding_box()
        assert panel["y"] >= box["y"] + box["height"] - 1
        assert phone.eval_on_selector("#view", "c => getComputedStyle(c).touchAction") == "none"
        # The panel's sections start folded but the first; a tap on a title opens it and its controls.
        assert phone.eval_on_selector_all("details.section", "ds => ds.map(d => d.open)") == [True] + [False] * 4
        assert not phone.locator("#intensity").is_visible()
        phone.click("#section_lights > summary")
        phone.locator("#intensity").scroll_into_view_if_needed()
        assert phone.locator("#intensity").is_visible()
        phone.locator("#screenshot").scroll_into_view_if_needed()
        assert phone.locator("#screenshot").is_enabled()
        # The help stays inside the frame (it ran over the panel's buttons, unreadable).
        phone.evaluate("window.scrollTo(0, 0)")
        phone.click("#help_toggle")
        help_box, frame = phone.locator("#help").bounding_box(), phone.locator("#view").bounding_box()
        assert help_box["y"] + help_box["height"] <= frame["y"] + frame["height"] + 1, (help_box, frame)
        phone.click("#help_close")


def test_the_actions_are_above_the_fold_at_800_pixels_height(page, server_url):
    context = page.context.browser.new_context(viewport={"width": 1280, "height": 800})
    desktop = context.new_page()
    try:
        desktop.goto(server_url)
        for button in ("#screenshot", "#reset_view", "#overlay_toggle", "#help_toggle"):
            box = desktop.locator(button).bounding_box()
            assert box is not None and box["y"] + box["height"] <= 800, button
        assert all(desktop.eval_on_selector_all("details.section", "ds => ds.map(d => d.open)"))
    finally:
        context.close()


def test_fit_renders_at_the_canvas_device_size_up_to_the_server_cap(page, server_url):
    # The module's page: a 720 px canvas at device scale 1 asks for more than the cap (256 here).
    assert page.eval_on_selector("#resolution", "e => e.value") == "fit"
    assert wait_for_stats(page, "s => !s.preview")["settings"]["width"] == 256
    # A small HiDPI-less window: half a device pixel per CSS pixel gives a frame under the cap.
    context = page.context.browser.new_context(viewport={"width": 400, "height": 700}, device_scale_factor=0.5)
    small = context.new_page()
    try:
        small.goto(server_url)
        css_width = small.eval_on_selector("#view", "c => c.clientWidth")
        expected = max(64, round(css_width * 0.5 / 16) * 16)
        assert expected < 256
        stats = wait_for_stats(small, f"s => !s.preview && s.settings.width === {expected}")
        assert stats["settings"]["height"] == expected
        small.wait_for_function(f"document.getElementById('view').width === {expected}")
        # A fixed choice overrides Fit.
        small.select_option("#resolution", "256")
        wait_for_stats(small, "s => !s.preview && s.settings.width === 256")
    finally:
        context.close()


def test_fewer_points_cut_the_points_per_ism_and_more_points_give_them_back(page):
    page.evaluate("window.scrollTo(0, 0)")
    before = wait_for_stats(page, "s => !s.preview")["settings"].get("points_per_ism", 2048)
    page.eval_on_selector("#point_count", "e => { e.value = 3; e.dispatchEvent(new Event('input')); }")
    wait_for_stats(page, "s => !s.preview && s.settings.points_per_ism === 1000", timeout_ms=60000)
    page.wait_for_timeout(300)  # the settled frame's restore has run
    assert page.eval_on_selector("#points_per_ism_out", "e => e.textContent") == "1000"  # in force
    page.eval_on_selector("#point_count", "e => { e.value = 5; e.dispatchEvent(new Event('input')); }")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.point_count === 100000", timeout_ms=60000)
    assert stats["settings"]["points_per_ism"] == before  # the user's 2048, not 1024


def test_gi_controls_a_method_does_not_use_are_disabled(page):
    page.evaluate("window.scrollTo(0, 0)")
    wait_for_stats(page, "s => !s.preview")
    enabled = "ids => ids.map((id) => !document.getElementById(id).disabled)"
    ids = ["vpl_count", "point_count", "points_per_ism", "ism_size", "ism_triangles", "bounces"]
    assert page.evaluate(f"({enabled})({ids})") == [True] * 6
    for method, expected in (("rsm", [True, True, False, False, False, True]),
                             ("ir", [True, True, False, True, False, True])):
        page.select_option("#method", method)
        wait_for_stats(page, f"s => !s.preview && s.settings.method === '{method}'", timeout_ms=60000)
        assert page.evaluate(f"({enabled})({ids})") == expected, method
    assert "not used by ir" in page.eval_on_selector("#points_per_ism", "e => e.closest('label').dataset.unusedBy")
    assert page.inner_text("#ism_size_name") == "VPL shadow map"  # ir's maps are no ISMs
    page.select_option("#method", "ism")
    wait_for_stats(page, "s => !s.preview && s.settings.method === 'ism'", timeout_ms=60000)
    assert page.evaluate(f"({enabled})({ids})") == [True] * 6
    assert page.inner_text("#ism_size_name") == "ISM"


def test_the_numbers_of_lights_seen_close_together_do_not_overlap(page):
    spots = page.evaluate("import('/static/js/marks.js').then((m) => { const labels = []; "
                          "return [[100, 100], [102, 101], [99, 103], [300, 50]]"
                          ".map((at) => m.labelSpot(at, 11, 1, labels)); })")
    assert spots[0] == [110, 92] and spots[3] == [310, 42]  # up right of the mark where there is room
    for i, a in enumerate(spots):
        for b in spots[:i]:
            assert abs(a[0] - b[0]) > 0.8 * 11 or abs(a[1] - b[1]) > 11, spots


def test_the_error_views_reference_takes_the_samples_the_path_budget_allows(page):
    # Fit's 640x640 x 256 spp is over the default 2^26 paths: the error view asks for 163 spp (the
    # stream's measurement fits the same way, server/stream/reference.py), not a refusal.
    wait_for_stats(page, "s => !s.preview")
    fitted = page.evaluate("import('/static/js/store.js').then((m) => [m.fittedReferenceSpp(640, 640), "
                           "m.fittedReferenceSpp(64, 64), m.fittedReferenceSpp(4096, 4096)])")
    limits = page.evaluate("window.ism.hello.limits")
    assert fitted == [int(limits["max_reference_paths"] // 640**2), 256, 256]
    assert fitted[0] == 163 and limits["min_fitted_spp"] == 16


def test_an_untouched_page_shares_no_point_settings_and_a_link_without_a_size_opens_at_fit(page, server_url):
    context = page.context.browser.new_context(viewport={"width": 1100, "height": 900})
    other = context.new_page()
    try:
        other.goto(server_url)
        stats = wait_for_stats(other, "s => !s.preview", timeout_ms=60000)
        # The URL follows each full frame (share.js, in the stats' own handler): an untouched page's
        # names only what differs from a new stream, here nothing of the points (their defaults).
        names = {pair.split("=")[0] for pair in other.evaluate("location.hash").lstrip("#").split("&")}
        assert "points_per_ism" not in names and "point_count" not in names, names
        assert "vpl_count" not in names, names  # the page starts at the server's stream_vpl_count
        narrow = context.new_page()  # Fit there is under the server's stream size (256 in these tests)
        narrow.set_viewport_size({"width": 240, "height": 700})
        narrow.goto(f"{server_url}/#vpl_count=32")
        shared = wait_for_stats(narrow, "s => !s.preview && s.settings.vpl_count === 32", timeout_ms=60000)
        fit = narrow.evaluate("Math.max(64, Math.min(256, Math.round(document.getElementById('view').clientWidth "
                              "* (window.devicePixelRatio || 1) / 16) * 16))")
        assert shared["settings"]["width"] == fit < stats["settings"]["width"], (fit, shared["settings"]["width"])
        assert narrow.eval_on_selector("#resolution", "e => e.value") == "fit"
    finally:
        context.close()


def test_a_refused_shared_size_falls_back_to_fit_and_an_unreadable_link_says_so(page, server_url):
    # #width=abc left the frame at the server's size under a select that said so, and Fit was lost;
    # a fragment that could not be read showed the default view without a word.
    context = page.context.browser.new_context(viewport={"width": 240, "height": 700})  # Fit under 256
    narrow = context.new_page()
    try:
        for fragment in ("#width=abc", "#width=100000&height=100000&vpl_count=32"):
            narrow.goto("about:blank")
            narrow.goto(f"{server_url}/{fragment}")
            fit = narrow.evaluate("Math.max(64, Math.min(256, Math.round(document.getElementById('view').clientWidth "
                                  "* (window.devicePixelRatio || 1) / 16) * 16))")
            stats = wait_for_stats(narrow, f"s => !s.preview && s.width === {fit}", timeout_ms=60000)
            assert stats["height"] == fit and narrow.eval_on_selector("#resolution", "e => e.value") == "fit"
            assert narrow.evaluate("window.ism.lastError.field") in ("width", "height")
        assert stats["settings"]["vpl_count"] == 32  # the rest of the view still applies
        narrow.goto("about:blank")
        narrow.goto(f"{server_url}/#{{bad json")
        wait_for_stats(narrow, "s => !s.preview", timeout_ms=60000)
        assert "could not be read" in narrow.inner_text("#error")
    finally:
        context.close()


def test_a_shared_url_with_one_bad_value_shows_the_rest_of_its_view(page, server_url):
    # The server applies a message all or nothing and the stream waits for the page's first one: the
    # bad value is refused in words, and the frame still comes, with the URL's other values.
    context = page.context.browser.new_context(viewport={"width": 1100, "height": 900})
    other = context.new_page()
    try:
        other.goto(f"{server_url}/#vpl_count=64&exposure=1&lights.0.cutoff_deg=-50")
        stats = wait_for_stats(other, "s => !s.preview && s.settings.vpl_count === 64 && s.settings.exposure === 1",
                               timeout_ms=60000)
        assert stats["settings"]["lights"][0]["cutoff_deg"] > 0
        assert "cutoff_deg" in other.evaluate("window.ism.lastError.field")
        assert other.eval_on_selector("#vpl_count", "e => e.value") == "6"  # log2 64: the panel shows it
    finally:
        context.close()


def test_a_shared_url_with_two_bad_values_names_both_and_keeps_fit(page, server_url):
    # Found walking the page as a new user: only the last refusal was shown, and the refused first
    # message's size in force (the server's default) turned Fit into a fixed size.
    context = page.context.browser.new_context(viewport={"width": 1100, "height": 900})
    other = context.new_page()
    try:
        other.goto(f"{server_url}/#method=foo&view=bar&vpl_count=64")
        wait_for_stats(other, "s => !s.preview && s.settings.vpl_count === 64", timeout_ms=60000)
        other.wait_for_function("document.getElementById('error_text').textContent.includes('view:')", timeout=10000)
        text = other.inner_text("#error_text")
        assert "method: must be one of" in text and "'foo'" in text and "'bar'" in text, text
        assert other.eval_on_selector("#resolution", "e => e.value") == "fit"
        assert "frame " in other.inner_text("#fps") and " ms" in other.inner_text("#fps")  # this frame's ms, named
    finally:
        context.close()


def test_a_shared_url_size_is_applied_whole_and_shown_in_its_shape(page, server_url):
    # A refused width must not leave the height applied (a stretched 512x256 frame under a "512²"
    # select); a shared non-square view is shown in its own shape and named as it is.
    context = page.context.browser.new_context(viewport={"width": 1100, "height": 900})
    other = context.new_page()
    try:
        other.goto(f"{server_url}/#width=-5&height=96&vpl_count=32")
        stats = wait_for_stats(other, "s => !s.preview && s.settings.vpl_count === 32", timeout_ms=60000)
        assert stats["width"] == stats["height"] != 96
        assert other.evaluate("window.ism.lastError.field") == "width"
        other.goto("about:blank")
        other.goto(f"{server_url}/#width=128&height=64")
        wait_for_stats(other, "s => !s.preview && s.width === 128 && s.height === 64", timeout_ms=60000)
        other.wait_for_function("document.querySelector('.frame').dataset.shape === '128/64'")
        assert other.eval_on_selector("#resolution", "e => e.value") == "128x64"
        assert "128×64" in other.eval_on_selector("#resolution", "e => e.selectedOptions[0].textContent")
        box = other.eval_on_selector(".frame", "e => [e.clientWidth, e.clientHeight]")
        assert abs(box[0] / box[1] - 2.0) < 0.02, box
        view = other.eval_on_selector("#view", "e => [e.clientWidth, e.clientHeight, e.width, e.height]")
        assert view[2:] == [128, 64] and abs(view[0] / view[1] - 2.0) < 0.02, view
    finally:
        context.close()


# The hello of a stream's first connection arrives HELD_MS late: controls set meanwhile must not go out
# ahead of the page's first message (the view it starts from), which the server answers first.
HOLD_HELLO = """(() => {
  const Real = window.WebSocket;
  window.WebSocket = class extends Real {
    set onmessage(handler) {
      let first = true;
      super.onmessage = (event) => {
        if (first && typeof event.data === "string") { first = false; setTimeout(() => handler(event), 1500); }
        else handler(event);
      };
    }
  };
})();"""


def test_controls_set_before_the_hello_go_with_the_first_message(page, server_url):
    # A control moved while the page connects (or Fit's resize) used to leave as message 1; a shared
    # view then went as message 2, and its refusal was not resent apart: vpl_count=32 was lost.
    context = page.context.browser.new_context(viewport={"width": 1100, "height": 900})
    context.add_init_script(HOLD_HELLO)
    other = context.new_page()
    try:
        for fragment, exposure in (("#width=-5&height=96&vpl_count=32", 0), ("", 1)):
            # Without a URL the page starts at the server's stream_vpl_count (64 here), not its own.
            other.goto("about:blank")
            other.goto(f"{server_url}/{fragment}")
            other.wait_for_function("window.ism.client && window.ism.client.isOpen && !window.ism.hello")
            other.eval_on_selector("#exposure", "e => { e.value = 1; e.dispatchEvent(new Event('input')); }")
            other.wait_for_timeout(300)  # animation frames pass: nothing may be sent yet
            assert other.evaluate("window.ism.client.sent") == 0
            # A shared URL is the whole view (what it leaves out is a new stream's default), so the
            # slider goes back to what is in force; without one the touch goes with the first message.
            vpls = 32 if fragment else 64
            stats = wait_for_stats(other, f"s => !s.preview && s.settings.vpl_count === {vpls} "
                                          f"&& (s.settings.exposure || 0) === {exposure}", timeout_ms=60000)
            assert stats["width"] == stats["height"] != 96
            assert other.eval_on_selector("#exposure", "e => Number(e.value)") == exposure
            if fragment:
                assert other.evaluate("window.ism.lastError.field") == "width"
    finally:
        context.close()


def test_a_shared_url_restores_the_same_view_and_frame(page, server_url):
    page.evaluate("window.scrollTo(0, 0)")
    page.eval_on_selector("#vpl_count", "e => { e.value = 5; e.dispatchEvent(new Event('input')); }")
    page.evaluate("window.ism.socket.send(JSON.stringify({orbit: [12, 4], exposure: 1, "
                  "objects: {short_block: {rotate_deg: [0, 30, 0]}}}))")
    stats = wait_for_stats(page, "s => s.settings.vpl_count === 32 && !s.preview && s.samples === s.max_samples "
                                 "&& s.settings.objects.short_block && s.settings.exposure === 1", timeout_ms=60000)
    page.wait_for_function(f"location.hash.length > 10 && Number(document.getElementById('view').dataset.frameId) "
                           f">= {stats['frame_id']}")
    url, pixels = page.url, canvas_pixels(page)
    # Readable and short: only what differs from a new stream, as name=value pairs.
    fragment = url.split("#", 1)[1]
    assert "vpl_count=32" in fragment and "objects.short_block.rotate_deg=0,30,0" in fragment and "%7B" not in fragment
    assert "point_count" not in fragment and len(fragment) < 400, fragment
    context = page.context.browser.new_context(viewport={"width": 1100, "height": 900})
    other = context.new_page()
    try:
        other.goto(url)
        restored = wait_for_stats(other, "s => !s.preview && s.samples === s.max_samples", timeout_ms=60000)
        first = other.evaluate("window.ism.recentStats[0]")
        shared = {**stats["settings"], "view": stats["settings"].get("view", "final")}  # a default is left out
        for key in ("camera", "lights", "objects", "vpl_count", "width", "view", "exposure"):
            assert restored["settings"].get(key, "final") == shared[key], key
            assert first["settings"].get(key, "final") == shared[key], f"the first frame is the shared view: {key}"
        assert first["frame_id"] == 1 and other.url == url, "no default frame first, and the URL stays"
        assert other.eval_on_selector("#vpl_count", "e => e.value") == "5"  # the panel shows them too
        assert other.eval_on_selector("#exposure", "e => e.value") == "1"
        other.wait_for_function(f"Number(document.getElementById('view').dataset.frameId) >= {restored['frame_id']}")
        # The same frame, bit for bit: a still view's frames draw fresh VPL sets (only a drag's previews
        # keep the stream's persisting set), so whatever history led to the view does not show.
        assert canvas_pixels(other) == pixels
    finally:
        context.close()


def test_a_slow_frame_shows_progress_and_cancel_returns_to_the_last_frame(page):
    page.evaluate("window.scrollTo(0, 0)")
    before = wait_for_stats(page, "s => !s.preview")["settings"]
    # 4096 VPLs at 1024 x 1024 take seconds here: the overlay says so, and Cancel goes back.
    page.evaluate("window.ism.socket.send(JSON.stringify({vpl_count: 4096, width: 1024, height: 1024}));"
                  "window.ism.sentAt = performance.now()")
    page.wait_for_function("!document.getElementById('busy').hidden", timeout=10000)
    assert "rendering" in page.inner_text("#busy_text")
    page.click("#cancel")
    page.wait_for_function("document.getElementById('busy').hidden", timeout=30000)
    slider = int(before["vpl_count"]).bit_length() - 1
    page.wait_for_function(f"document.getElementById('vpl_count').value === '{slider}'", timeout=10000)
    stats = wait_for_stats(page, f"s => s.frame_id > 0 && s.settings.vpl_count === {before['vpl_count']}",
                           timeout_ms=30000)
    assert stats["settings"]["width"] == before["width"]


def test_switching_to_sponza_sets_the_light_controls_and_nudging_them_keeps_it_lit(page):
    from conftest import requires_scene

    requires_scene("sponza/sponza.glb")
    page.evaluate("window.scrollTo(0, 0)")
    page.select_option("#scene", "sponza/sponza.glb")
    stats = wait_for_stats(page, "s => s.settings.scene === 'sponza/sponza.glb' && !s.preview", timeout_ms=60000)
    light = stats["settings"]["light"]
    page.wait_for_function(f"Math.abs(Number(document.getElementById('intensity').value) - "
                           f"Math.log10({light['intensity'][0]})) < 0.05")
    assert page.eval_on_selector("#cutoff", "e => Number(e.value)") == light["cutoff_deg"]
    # The slider says the value in force (300 W/sr), not its position rounded to a step (316).
    page.wait_for_function(f"document.getElementById('intensity_out').textContent === '{light['intensity'][0]:g}'")
    lit = sum(canvas_pixels(page)[0::4])
    for slider in ("cutoff", "beam", "intensity"):
        page.focus(f"#{slider}")
        page.keyboard.press("ArrowLeft")
    after = wait_for_stats(page, f"s => !s.preview && s.settings.light.beam_deg === {light['beam_deg'] - 1} && "
                                 f"s.settings.light.intensity[0] < {light['intensity'][0]}")["settings"]["light"]
    assert after["intensity"][0] > 0.5 * light["intensity"][0]  # one step, not back to 1 W/sr
    assert after["cutoff_deg"] == light["cutoff_deg"] - 1
    page.wait_for_timeout(500)
    assert sum(canvas_pixels(page)[0::4]) > 0.5 * lit  # still lit
    page.select_option("#scene", "cornell_box")
    wait_for_stats(page, "s => s.settings.scene === 'cornell_box' && !s.preview", timeout_ms=60000)


def test_a_beam_moved_past_the_cutoff_pushes_the_cutoff_and_a_cutoff_below_the_beam_pulls_it(page):
    # The beam snapped back to the cutoff without a word, which read as a broken slider.
    page.evaluate("window.scrollTo(0, 0)")
    wait_for_stats(page, "s => !s.preview")
    set_value = ("([id, v]) => { const e = document.getElementById(id); e.value = v; "
                 "e.dispatchEvent(new Event('input')); }")
    page.evaluate(set_value, ["cutoff", 20])
    light = wait_for_stats(page, "s => !s.preview && s.settings.light.cutoff_deg === 20")["settings"]["light"]
    assert light["beam_deg"] <= 20
    page.evaluate(set_value, ["beam", 50])
    light = wait_for_stats(page, "s => !s.preview && s.settings.light.beam_deg === 50")["settings"]["light"]
    assert light["cutoff_deg"] == 50
    page.wait_for_function("Number(document.getElementById('cutoff').value) === 50")
    page.evaluate(set_value, ["cutoff", 30])
    light = wait_for_stats(page, "s => !s.preview && s.settings.light.cutoff_deg === 30")["settings"]["light"]
    assert light["beam_deg"] == 30 and page.evaluate("window.ism.lastError") is None
    page.select_option("#light_preset", "default")  # the scene's light again, for the tests after this one
    wait_for_stats(page, "s => !s.preview && s.settings.light.cutoff_deg === 60")


def test_the_tone_map_is_a_control_and_the_frame_follows_it(page):
    # The hello offered tone_map (its field's choices) but the page had no control for it.
    page.evaluate("window.scrollTo(0, 0)")
    options = page.eval_on_selector_all("#tone_map option", "os => os.map(o => o.value)")
    assert options == ["aces", "reinhard", "clamp"], options
    assert page.eval_on_selector("#tone_map", "e => e.value") == "aces"
    wait_for_stats(page, "s => !s.preview")
    page.wait_for_timeout(300)
    before = canvas_pixels(page)
    page.select_option("#tone_map", "clamp")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.tone_map === 'clamp'")
    page.wait_for_function(f"Number(document.getElementById('view').dataset.frameId) >= {stats['frame_id']}")
    assert canvas_pixels(page) != before
    page.select_option("#tone_map", "aces")
    wait_for_stats(page, "s => !s.preview && s.settings.tone_map === 'aces'")


def test_two_light_sliders_moved_within_one_animation_frame_both_apply(page):
    # The page batches controls per animation frame; a light's fields are merged, not replaced, so the
    # cone's change is not lost to the intensity's that follows it in the same frame.
    page.evaluate("window.scrollTo(0, 0)")
    light = wait_for_stats(page, "s => !s.preview")["settings"]["light"]
    page.evaluate("""() => {
        for (const id of ['cutoff', 'intensity']) {
            const input = document.getElementById(id);
            input.value = Number(input.value) - 2 * Number(input.step);
            input.dispatchEvent(new Event('input'));
        }
    }""")
    after = wait_for_stats(page, f"s => !s.preview && s.settings.light.intensity[0] < {light['intensity'][0]}")
    assert after["settings"]["light"]["cutoff_deg"] < light["cutoff_deg"]
    assert after["settings"]["light"]["beam_deg"] == light["beam_deg"]  # the other fields stay
    page.select_option("#light_preset", "default")  # the scene's light again, for the tests after this one
    wait_for_stats(page, f"s => !s.preview && s.settings.light.cutoff_deg === {light['cutoff_deg']}")


def test_switching_scenes_sets_the_scene_exposure(page):
    from conftest import requires_scene

    requires_scene("sibenik/sibenik.obj")
    page.evaluate("window.scrollTo(0, 0)")
    assert page.eval_on_selector("#scene", "e => e.selectedOptions[0].textContent") == "Cornell box"
    page.select_option("#scene", "sibenik/sibenik.obj")
    # Loading a scene says so (the first time it takes seconds here), by the scene's title.
    page.wait_for_function("window.ism.loading === 'Sibenik (OBJ)'", timeout=5000)
    page.wait_for_function("document.getElementById('busy').hidden || "
                           "document.getElementById('busy_text').textContent.includes('loading Sibenik (OBJ)')")
    stats = wait_for_stats(page, "s => s.settings.scene === 'sibenik/sibenik.obj' && !s.preview", timeout_ms=60000)
    assert stats["settings"]["exposure"] == 1.5  # the scene's own (renderer/scene.py's preset)
    page.wait_for_function("document.getElementById('exposure').value === '1.5'")
    page.select_option("#scene", "cornell_box")
    stats = wait_for_stats(page, "s => s.settings.scene === 'cornell_box' && !s.preview", timeout_ms=60000)
    assert stats["settings"]["exposure"] == 0.0
    page.wait_for_function("document.getElementById('exposure').value === '0'")


def test_a_sun_over_the_closed_box_says_why_the_frame_is_black(page):
    page.evaluate("window.scrollTo(0, 0)")
    page.select_option("#scene", "cornell/CornellBox-Original.obj")
    wait_for_stats(page, "s => s.settings.scene === 'cornell/CornellBox-Original.obj' && !s.preview", timeout_ms=60000)
    assert page.is_hidden("#unlit")
    page.select_option("#light_type", "directional")
    wait_for_stats(page, "s => !s.preview && s.settings.light.type === 'directional' && s.unlit")
    assert page.is_visible("#unlit") and "sun lights what is open to the sky" in page.inner_text("#unlit")
    page.select_option("#light_type", "spot")
    wait_for_stats(page, "s => !s.preview && s.settings.light.type === 'spot'")
    assert page.is_hidden("#unlit")
    page.select_option("#scene", "cornell_box")
    wait_for_stats(page, "s => s.settings.scene === 'cornell_box' && !s.preview", timeout_ms=60000)


def test_sibeniks_sun_preset_replaces_the_lights_and_the_select_says_which_is_in_force(page):
    from conftest import requires_scene

    from renderer.scenes.presets import SCENE_PRESETS

    requires_scene("sibenik/sibenik.obj")
    sun = SCENE_PRESETS["sibenik"].light_presets["sun"]
    page.evaluate("window.scrollTo(0, 0)")
    page.wait_for_function("[...document.querySelectorAll('#light_preset option')].map(o => o.value).join() "
                           "=== 'default'")  # the Cornell box has its own light only
    page.select_option("#scene", "sibenik/sibenik.obj")
    wait_for_stats(page, "s => s.settings.scene === 'sibenik/sibenik.obj' && !s.preview", timeout_ms=60000)
    page.wait_for_function("document.getElementById('light_preset').value === 'default'")
    assert page.eval_on_selector_all("#light_preset option", "o => o.map(x => x.value)") == ["default", "sun"]
    page.select_option("#vpl_sampling", "importance")  # the user's own choice, which the sun's replaces
    wait_for_stats(page, "s => !s.preview && s.settings.vpl_sampling === 'importance'", timeout_ms=60000)
    page.select_option("#light_preset", "sun")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.light.type === 'directional'", timeout_ms=60000)
    assert stats["settings"]["light"]["direction"] == pytest.approx(sun["direction"])
    assert page.eval_on_selector("#light_type", "e => e.value") == "directional"
    # The sun goes with VPLs drawn toward the view (its equal-flux ones land on the roof outside).
    assert stats["settings"]["vpl_sampling"] == "view"
    assert page.eval_on_selector("#vpl_sampling", "e => e.value") == "view"
    # A slider moved off the preset: the select says "custom", and offers the preset again.
    page.focus("#intensity")
    page.keyboard.press("ArrowLeft")
    wait_for_stats(page, f"s => !s.preview && s.settings.light.irradiance[0] < {sun['irradiance'][0]}")
    page.wait_for_function("document.getElementById('light_preset').value === 'custom'")
    page.select_option("#light_preset", "default")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.light.type === 'spot'", timeout_ms=60000)
    page.wait_for_function("document.getElementById('light_preset').value === 'default'")
    assert stats["settings"]["vpl_sampling"] == "importance"  # the scene's spot: the user's choice again
    page.wait_for_function("document.getElementById('vpl_sampling').value === 'importance'")
    page.select_option("#vpl_sampling", "flux")
    page.select_option("#scene", "cornell_box")
    wait_for_stats(page, "s => s.settings.scene === 'cornell_box' && !s.preview", timeout_ms=60000)

# -- issue 21: the page tells the truth ---------------------------------------------------------------
def send_controls(page, controls: str) -> None:
    page.evaluate(f"window.ism.socket.send(JSON.stringify({controls}))")


def test_a_refused_control_goes_back_to_the_value_in_force_and_says_why(page):
    page.select_option("#viewmode", "final")
    wait_for_stats(page, "s => !s.preview && s.settings.view === 'final'")
    # The View select offers only the method's own views (ir.depth is ir's, not ism's) ...
    views = page.eval_on_selector_all("#viewmode option", "options => options.map(o => o.value)")
    assert "ir.depth" not in views and "ism.filled" in views
    # ... and a view asked for anyway is refused: the select shows what the frame uses, the message says
    # why, and nothing waits for a frame that will not come.
    page.eval_on_selector("#viewmode", "e => { e.add(new Option('ir.depth', 'ir.depth')); e.value = 'ir.depth'; "
                                       "e.dispatchEvent(new Event('change')); }")
    page.wait_for_function("!document.getElementById('error').hidden", timeout=10000)
    assert "Not applied" in page.inner_text("#error") and page.evaluate("window.ism.lastError.field") == "view"
    page.wait_for_function("document.getElementById('viewmode').value === 'final'", timeout=5000)
    assert page.evaluate("window.ism.client.waiting") is False
    page.wait_for_timeout(500)
    assert page.is_hidden("#busy"), "no 'rendering…' for a refused control"
    # A refused slider goes back too (a zoom of 0 is refused whatever the view).
    page.eval_on_selector("#vpl_count", "e => { e.value = 3; e.dispatchEvent(new Event('input')); }")
    send_controls(page, "{zoom: 0}")
    page.wait_for_function("window.ism.lastError.field === 'zoom'", timeout=10000)
    wait_for_stats(page, "s => !s.preview && s.settings.vpl_count === 8")
    assert page.eval_on_selector("#vpl_count", "e => e.value") == "3"
    page.click("#error_close")
    # A field the stream reports only once set (bounces, at its default 1) goes back as well: more VPLs
    # than points is refused with 2 bounces, and the select shows 1 again, so choosing 2 later sends it.
    send_controls(page, "{vpl_count: 1024, point_count: 1000, points_per_ism: 1000, bounces: 1}")
    wait_for_stats(page, "s => !s.preview && s.settings.point_count === 1000 && s.settings.vpl_count === 1024")
    page.select_option("#bounces", "2")
    page.wait_for_function("window.ism.lastError && window.ism.lastError.field === 'vpl_count'", timeout=10000)
    page.wait_for_function("document.getElementById('bounces').value === '1'", timeout=5000)
    page.click("#error_close")
    send_controls(page, "{vpl_count: 8, point_count: 100000, points_per_ism: 2048}")
    wait_for_stats(page, "s => !s.preview && s.settings.vpl_count === 8 && s.settings.point_count === 100000")


def test_quick_clicks_on_add_and_remove_build_on_the_lights_sent_and_panels_cover_the_marks(page):
    wait_for_stats(page, "s => !s.preview")
    for _ in range(3):  # faster than a frame: each builds on the list the last one sent
        page.click("#light_add")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.lights.length === 4", timeout_ms=60000)
    intensities = [light["intensity"][0] for light in stats["settings"]["lights"][1:]]
    assert len(set(intensities)) == 1, intensities  # a quarter of the brightest each, not of the last
    # Up to eight, each inside the scene's box and apart from the others: stepped ever further aside,
    # five of eight used to land behind the box's green wall.
    for _ in range(4):
        page.click("#light_add")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.lights.length === 8", timeout_ms=60000)
    low, high = np.array(stats["scene_bounds"])
    points = np.array([light["position"] for light in stats["settings"]["lights"][1:]])
    assert np.all(points > low) and np.all(points < high), points
    assert min(np.linalg.norm(a - b) for i, a in enumerate(points) for b in points[i + 1:]) > 0.05, points
    for _ in range(7):
        page.click("#light_remove")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.lights.length === 1", timeout_ms=60000)
    assert stats["settings"]["lights"][0]["type"] == "spot", "the scene's light stays"
    # The page's panels over the frame lie above the light marks.
    marks = page.evaluate("Number(getComputedStyle(document.getElementById('marks')).zIndex)")
    for panel in ("help", "error", "stale"):
        assert page.evaluate(f"Number(getComputedStyle(document.getElementById('{panel}')).zIndex)") > marks


@pytest.mark.skipif(importlib.util.find_spec("mitsuba") is None, reason="Mitsuba 3 is not installed")
def test_the_path_tracer_renders_within_the_path_budget_and_counts_its_spp(page):
    # 256 x 256 x 4096 spp is over this server's 2^26 paths: the frame is made smaller, not refused,
    # the Method select keeps saying reference and the overlay says spp and the size.
    wait_for_stats(page, "s => !s.preview")  # the stream is open (run alone, this test is the first)
    send_controls(page, "{reference_spp: 4096}")
    page.select_option("#method", "reference")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.method === 'reference' && s.samples >= 16",
                           timeout_ms=120000)
    assert stats["width"] * stats["height"] * 4096 <= 2**26 < 256 * 256 * 4096 and stats["max_samples"] == 4096
    assert page.eval_on_selector("#method", "e => e.value") == "reference"
    fps = page.inner_text("#fps")
    assert "spp" in fps and "VPLs" not in fps and "path budget" in fps, fps
    assert "spp" in page.inner_text("#progress_text") and "/ 4096" in page.inner_text("#progress_text")
    # The elapsed time goes on between frames (a chunk of paths can take a minute), not only at each.
    before = page.evaluate("[window.ism.lastStats.frame_id, document.getElementById('progress_text').textContent]")
    page.wait_for_timeout(2200)
    after = page.evaluate("[window.ism.lastStats.frame_id, document.getElementById('progress_text').textContent]")
    assert after[0] != before[0] or after[1] != before[1], (before, after)
    # The samples slider (frames of a raster method) says what counts instead, and is off.
    assert page.eval_on_selector("#max_samples", "e => e.disabled")
    assert "4096 spp" in page.eval_on_selector("#max_samples", "e => e.closest('label').dataset.unusedBy")
    # Stop holds the accumulation where it is.
    page.click("#progress_stop")
    page.wait_for_timeout(3000)
    held = page.evaluate("window.ism.lastStats.samples")
    page.wait_for_timeout(2000)
    assert page.evaluate("window.ism.lastStats.samples") == held
    # The row stays and says where it stopped (it used to vanish), and Resume goes on from there.
    assert page.is_visible("#progress") and page.inner_text("#progress_text") == f"stopped at {held} / 4096 spp"
    assert page.is_hidden("#progress_stop")
    page.click("#progress_resume")
    wait_for_stats(page, f"s => !s.preview && s.samples > {held}", timeout_ms=120000)
    assert page.is_visible("#progress_stop") and page.is_hidden("#progress_resume")
    send_controls(page, "{reference_spp: 256}")
    page.select_option("#method", "ism")
    wait_for_stats(page, "s => !s.preview && s.settings.method === 'ism'")
    assert not page.eval_on_selector("#max_samples", "e => e.disabled")


@pytest.mark.skipif(importlib.util.find_spec("mitsuba") is None, reason="Mitsuba 3 is not installed")
def test_measuring_is_a_job_with_progress_and_cancel(page):
    import random

    send_controls(page, f"{{seed: {random.randrange(1, 2**30)}, reference_spp: 64}}")  # not in the cache
    wait_for_stats(page, "s => !s.preview && s.settings.reference_spp === 64")
    page.click("#reference")
    page.wait_for_selector("#job_reference", state="visible", timeout=30000)
    assert page.is_disabled("#reference") and "measuring" in page.inner_text("#job_reference")
    page.click("#job_reference_cancel")
    page.wait_for_selector("#job_reference", state="detached", timeout=10000)
    assert page.is_enabled("#reference")
    send_controls(page, "{seed: 0, reference_spp: 256}")
    wait_for_stats(page, "s => !s.preview && s.settings.seed === 0")


def test_compared_halves_are_labelled_and_the_split_stays_on_the_frame(page):
    page.select_option("#compare_mode", "rsm")
    page.wait_for_function("window.ism.compare && window.ism.compare.frames > 0", timeout=30000)
    page.wait_for_function("document.getElementById('label_compare').textContent.startsWith('rsm')")
    assert page.inner_text("#label_main").startswith("ism")
    split, frame = page.locator("#split").bounding_box(), page.locator("#view").bounding_box()
    assert split["y"] >= frame["y"] - 1 and split["y"] + split["height"] <= frame["y"] + frame["height"] + 1
    # The compared stream's refusals show like the main one's.
    page.evaluate("window.ism.compare.client.send({vpl_count: 0})")
    page.wait_for_function("document.getElementById('error_text').textContent.startsWith('Compared rsm')",
                           timeout=10000)
    page.select_option("#compare_mode", "")
    assert not page.is_visible("#label_main")


def test_the_frame_shows_the_lights_and_the_selected_object(page):
    send_controls(page, "{scene: 'cornell_box'}")
    stats = wait_for_stats(page, "s => !s.preview && s.settings.camera.position[2] === -0.8")
    # The spot's marker where the light projects (its camera: the stats'), the box of a picked object.
    spot = page.evaluate("""() => {
        const s = window.ism.lastStats, m = document.getElementById('marks');
        const p = s.settings.lights[0].position, c = s.settings.camera;
        const f = [0, 1, 2].map(i => c.target[i] - c.position[i]), d = [0, 1, 2].map(i => p[i] - c.position[i]);
        const n = Math.hypot(...f), depth = d.reduce((a, v, i) => a + v * f[i], 0) / n;
        const half = Math.tan(c.fov_y * Math.PI / 360);
        const y = d[1] / (depth * half);  // the camera looks along +z with y up: up is world y
        return { x: m.width / 2, y: (1 - y) / 2 * m.height, alpha: m.getContext('2d').getImageData(
            m.width / 2, (1 - y) / 2 * m.height, 1, 1).data[3] };
    }""")
    assert spot["alpha"] > 0, spot
    box = page.locator("#view").bounding_box()
    started = page.evaluate("performance.now()")
    page.mouse.click(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5)
    page.wait_for_function("window.ism.picked === 'tall_block'", timeout=10000)
    print(f"pick answered in {page.evaluate('performance.now()') - started:.0f} ms (click to picked)")
    stats = wait_for_stats(page, "s => s.settings.object === 'tall_block' && s.outline")
    teal = page.evaluate("""() => { const m = document.getElementById('marks');
        const d = m.getContext('2d').getImageData(0, 0, m.width, m.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i + 3] > 0 && d[i + 1] > 150 && d[i] < 150) n++; return n; }""")
    assert teal > 50, "the selected object's outline is drawn"
    # A new light goes where it lights the scene, away from the others, and does not wash it out.
    before = sum(canvas_pixels(page)[0::4])
    page.click("#light_add")
    stats = wait_for_stats(page, "s => s.settings.lights.length === 2 && !s.preview")
    spot, added = stats["settings"]["lights"]
    assert math.dist(spot["position"], added["position"]) > 0.1
    assert all(0 < v < 0.56 for v in added["position"]), "inside the box"
    page.wait_for_timeout(300)
    assert sum(canvas_pixels(page)[0::4]) < 1.5 * before
    page.click("#light_remove")
    wait_for_stats(page, "s => s.settings.lights.length === 1 && !s.preview")


def test_the_overlay_is_compact_and_every_control_explains_itself(page):
    wait_for_stats(page, "s => !s.preview")
    overlay, frame = page.locator("#overlay").bounding_box(), page.locator("#view").bounding_box()
    assert overlay["height"] * overlay["width"] <= 0.1 * frame["height"] * frame["width"], overlay
    page.click("#overlay_more")
    assert page.is_visible("#passlegend")
    order = page.evaluate("[...document.querySelectorAll('#passlegend span')].map(s => s.textContent.split(' ')[0])")
    page.select_option("#viewmode", "direct")
    wait_for_stats(page, "s => !s.preview && s.settings.view === 'direct'")
    page.select_option("#viewmode", "final")
    wait_for_stats(page, "s => !s.preview && s.settings.view === 'final' && s.samples === s.max_samples")
    again = page.evaluate("[...document.querySelectorAll('#passlegend span')].map(s => s.textContent.split(' ')[0])")
    assert [name for name in again if name in order] == [name for name in order if name in again], (order, again)
    page.click("#overlay_more")
    untold = page.evaluate("""() => [...document.querySelectorAll('.panel input, .panel select, .panel button')]
        .filter(e => !(e.title || (e.closest('label') && e.closest('label').title))).map(e => e.id)""")
    assert untold == [], untold
    assert page.eval_on_selector("#vpl_count", "e => e.closest('label').querySelector('.scale').textContent") == "log₂"
    assert "virtual point lights" in page.eval_on_selector("#vpl_count", "e => e.title")
    assert "Sibenik" in page.eval_on_selector_all("#scene option", "os => os.map(o => o.textContent).join()")


def test_still_buffer_views_come_lossless_and_contrast_stretched(page):
    page.select_option("#viewmode", "ism.filled")
    wait_for_stats(page, "s => !s.preview && s.settings.view === 'ism.filled'")
    page.wait_for_function("document.getElementById('view').dataset.format === '2'")  # PNG
    page.wait_for_timeout(300)
    reds = sorted(canvas_pixels(page)[0::4])
    assert reds[int(0.99 * len(reds))] - reds[int(0.01 * len(reds))] > 200, "stretched over the range"
    page.select_option("#viewmode", "final")
    wait_for_stats(page, "s => !s.preview && s.settings.view === 'final'")
    page.wait_for_function("document.getElementById('view').dataset.format === '1'")  # JPEG


def test_the_desktop_frame_stays_in_view_while_the_panel_scrolls(page, server_url):
    with another_page(page, server_url, viewport={"width": 1280, "height": 800}) as desktop:
        wait_for_stats(desktop, "s => !s.preview")
        assert desktop.evaluate("document.documentElement.scrollHeight <= innerHeight + 1"), "the page does not scroll"
        desktop.locator("#object_reset").scroll_into_view_if_needed()
        frame = desktop.locator("#view").bounding_box()
        assert frame["y"] >= 0 and frame["y"] + frame["height"] <= 800 and frame["width"] >= 600, frame
        assert desktop.locator("#object_reset").bounding_box()["y"] < 800
        columns = desktop.eval_on_selector(".panel", "p => getComputedStyle(p).gridTemplateColumns.split(' ').length")
        assert columns >= 2, "the panel uses the width the frame leaves"


def test_a_phone_gets_touch_hints_big_targets_and_a_turn_scaled_to_its_frame(page, server_url):
    with another_page(page, server_url, **PHONE) as phone:
        start = wait_for_stats(phone, "s => !s.preview")
        assert phone.is_visible(".hint .for-touch") and not phone.is_visible(".hint .for-mouse")
        small = phone.evaluate("""() => [...document.querySelectorAll('.actions button, .panel select, summary')]
            .filter(e => e.offsetParent && e.getBoundingClientRect().height < 44).map(e => e.id || e.textContent)""")
        assert small == [], small
        # A 90 px swipe on a ~370 px frame turns 150 * 90 / width degrees about the box's middle: the
        # camera still faces the box.
        width = phone.eval_on_selector("#view", "c => c.clientWidth")
        box = phone.locator("#view").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        touch = phone.context.new_cdp_session(phone)  # a real touch: its pointer events come from the browser
        touch.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": cx, "y": cy}]})
        for step in range(1, 10):
            point = {"x": cx + 10 * step, "y": cy}
            touch.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [point]})
            phone.wait_for_timeout(20)
        touch.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
        moved = wait_for_stats(phone, f"s => !s.preview && s.frame_id > {start['frame_id']} && "
                                      f"s.settings.camera.position[0] !== {start['settings']['camera']['position'][0]}")
        camera = moved["settings"]["camera"]
        offset = [p - t for p, t in zip(camera["position"], camera["target"], strict=True)]
        yaw = math.degrees(math.atan2(abs(offset[0]), -offset[2]))
        assert yaw == pytest.approx(150 * 90 / width, abs=3), yaw
        assert all(0 < t < 0.56 for t in camera["target"]), "the pivot is inside the box"


def test_the_api_docs_page_shows_the_endpoints(page, server_url):
    # Swagger UI from the server's own copy (fastapi-offline): it renders the schema's operations.
    with another_page(page, f"{server_url}/docs") as docs:
        docs.wait_for_selector(".opblock", timeout=30000)
        paths = docs.eval_on_selector_all(".opblock-summary-path", "els => els.map(e => e.textContent)")
        assert any("/api/render" in p for p in paths), paths
