"""The report of a real run, opened in headless Chromium and used as a person would.

Debian's chromium, driven by Playwright (no browser is downloaded). Each test acts on the page (slider,
flip key, exposure, wheel zoom, pointer, matrix sort and filter) and checks what changed on screen, from
screenshots of the canvases or the table as shown.
"""

from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from fxval.cache import RenderCache
from fxval.run import plan, run
from fxval.viewdata import decode, read_view

RES = (192, 108)


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    """A real run: shading (with its interior mask) and two SSAO variants in both modes, small."""
    out = tmp_path_factory.mktemp("browser") / "report"
    cache = RenderCache(Path(os.environ.get("FXVAL_CACHE_DIR") or tmp_path_factory.mktemp("cache")))
    specs = plan(["shading"], resolution=RES) + plan(["ssao"], variants=["flat", "gtao"], resolution=RES)
    run(specs, out, cache=cache, quiet=True, command="fxval run (browser test)")
    return out


@pytest.fixture()
def page(browser, report):
    """The report page, with every request it makes and every script error it raises recorded."""
    pg = browser.new_page(viewport={"width": 1400, "height": 900})
    pg.requests, pg.errors = [], []
    pg.on("request", lambda r: pg.requests.append(r.url))
    pg.on("pageerror", lambda e: pg.errors.append(str(e)))
    pg.on("console", lambda m: pg.errors.append(m.text) if m.type == "error" else None)
    pg.goto((report / "index.html").as_uri())
    yield pg
    assert pg.errors == []
    pg.close()


def _viewer(page, case_id: str):
    viewer = page.locator(f'section.case[id="{case_id}"] .viewer')
    viewer.scroll_into_view_if_needed()
    page.wait_for_selector(f'section.case[id="{case_id}"] .viewer[data-state=ready]', timeout=30000)
    viewer.locator(".toolbar").hover()  # the viewer is the active one (F keys), no pixel is marked
    return viewer


def _shot(locator) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(locator.screenshot())).convert("RGB")).astype(np.float64)


def test_opens_from_disk_without_network(page, report):
    _viewer(page, "ssao-gtao-atrium-isolated")
    assert page.locator(".banner").text_content().startswith(("PASS", "FAIL"))
    assert page.requests, "the page made no requests at all?"
    assert all(url.startswith(("file://", "data:")) for url in page.requests), page.requests
    assert not list(report.rglob("*.exr"))  # EXRs only with --exr
    size = sum(f.stat().st_size for f in report.rglob("*") if f.is_file())
    assert size < 20e6 * (RES[0] * RES[1]) / (640 * 360)  # the 20 MB of a default run, scaled to this size


def test_swipe_slider_moves_the_split(page):
    # ssao/flat is white everywhere; its reference is not: what is left of the split is the reference.
    viewer = _viewer(page, "ssao-flat-atrium-isolated")
    main = viewer.locator('canvas[data-role="main"]')
    before = _shot(main)
    w = before.shape[1]
    slider = viewer.locator("input.swipe")
    box = slider.bounding_box()
    page.mouse.click(box["x"] + 0.1 * box["width"], box["y"] + box["height"] / 2)
    after = _shot(main)
    band = slice(int(0.15 * w), int(0.45 * w))  # reference before, realtime after
    assert after[:, band].mean() > before[:, band].mean() + 5  # AO darkens the reference by ~5%
    assert np.abs(after[:, band] - 255).mean() < 1  # now the white realtime image
    right = slice(int(0.6 * w), int(0.95 * w))  # realtime in both
    assert np.abs(after[:, right] - before[:, right]).mean() < 1
    assert float(slider.input_value()) < 200

    def split_at(shot):  # the yellow line between the two sides
        yellow = (shot[..., 0] > 200) & (shot[..., 1] > 200) & (shot[..., 2] < 120)
        return np.flatnonzero(yellow.mean(axis=0) > 0.9).mean() / shot.shape[1]

    assert abs(split_at(before) - 0.5) < 0.02 and abs(split_at(after) - 0.1) < 0.03
    # The line itself can be dragged too, and the slider follows it.
    canvas = main.bounding_box()
    page.mouse.move(canvas["x"] + split_at(after) * canvas["width"], canvas["y"] + canvas["height"] / 2)
    page.mouse.down()
    page.mouse.move(canvas["x"] + 0.8 * canvas["width"], canvas["y"] + canvas["height"] / 2, steps=5)
    page.mouse.up()
    page.mouse.move(canvas["x"] - 20, canvas["y"] - 20)  # off the image: no pixel marker in the shot
    dragged = _shot(main)
    assert abs(split_at(dragged) - 0.8) < 0.03
    assert abs(float(slider.input_value()) - 800) < 30


def test_flip_key_toggles_reference_and_realtime(page):
    viewer = _viewer(page, "ssao-flat-atrium-isolated")
    page.keyboard.press("f")  # into flip mode, showing the reference
    assert viewer.get_attribute("data-mode") == "flip"
    main = viewer.locator('canvas[data-role="main"]')
    shown = [_shot(main)]
    page.keyboard.press("f")
    shown.append(_shot(main))
    page.keyboard.press("f")
    shown.append(_shot(main))
    reference, realtime, reference_again = shown
    lower = slice(reference.shape[0] // 3, None)  # below the corner label
    assert realtime[lower].mean() > reference[lower].mean() + 5  # flat AO is white, the reference is not
    assert np.abs(realtime[lower] - 255).mean() < 2
    assert np.abs(reference_again - reference).mean() < 0.5


def test_exposure_acts_on_the_hdr_data(page):
    viewer = _viewer(page, "shading-blinn_phong-calibration-end_to_end")
    main = viewer.locator('canvas[data-role="main"]')
    before = _shot(main)
    exposure = viewer.locator("input.exposure")
    exposure.focus()
    for _ in range(8):  # +2 EV in steps of 0.25
        page.keyboard.press("ArrowRight")
    assert viewer.locator("output.exposure-value").text_content() == "+2.00 EV"
    after = _shot(main)
    lit = before.max(axis=-1) > 20
    assert after[lit].mean() > before[lit].mean() + 30
    # The browser's tonemap is fxval.compare.tonemap: values that were clipped stay clipped, none darken.
    assert (after.max(axis=-1)[lit] >= before.max(axis=-1)[lit] - 2).mean() > 0.99


def test_wheel_zoom_keeps_every_image_in_step(page):
    viewer = _viewer(page, "ssao-gtao-atrium-isolated")
    main = viewer.locator('canvas[data-role="main"]')
    error = viewer.locator('canvas[data-role="error"]')
    before_main, before_error = _shot(main), _shot(error)
    zoom_before = float(viewer.get_attribute("data-zoom"))
    error.hover()
    page.mouse.wheel(0, -300)  # zoom in on the FLIP map
    page.wait_for_function(f"document.querySelector('section.case[id=\"ssao-gtao-atrium-isolated\"] .viewer')"
                           f".dataset.zoom > {zoom_before * 1.2}")
    zoom_after = float(viewer.get_attribute("data-zoom"))
    assert zoom_after > zoom_before * 1.2
    assert viewer.locator(".zoom-value").text_content() == f"{round(zoom_after * 100)}%"
    assert np.abs(_shot(main) - before_main).mean() > 2  # the swipe image zoomed too
    assert np.abs(_shot(error) - before_error).mean() > 2
    # Side by side: the reference and realtime canvases show the same zoom.
    viewer.locator('button[data-mode="side"]').click()
    assert float(viewer.get_attribute("data-zoom")) < zoom_after  # 3 canvases: each smaller, same view
    viewer.locator("button.fit").click()
    assert viewer.locator('canvas[data-role="reference"]').is_visible()
    assert viewer.locator('canvas[data-role="realtime"]').is_visible()


def test_pixel_values_under_the_cursor(page, report):
    case_id = "shading-blinn_phong-calibration-end_to_end"
    viewer = _viewer(page, case_id)
    viewer.locator('button[data-mode="side"]').click()
    canvas = viewer.locator('canvas[data-role="realtime"]')
    box = canvas.bounding_box()
    page.mouse.move(box["x"] + 0.5 * box["width"], box["y"] + 0.6 * box["height"])
    readout = viewer.locator(".readout")
    text = readout.text_content()
    x, y = int(readout.get_attribute("data-x")), int(readout.get_attribute("data-y"))
    assert abs(x - RES[0] * 0.5) <= 1 and abs(y - RES[1] * 0.6) <= 1
    results = json.loads((report / "results.json").read_text())
    case = next(c for c in results["cases"] if c["effect"] == "shading")
    for key, label in (("reference_view", "reference"), ("realtime_view", "realtime")):
        values = decode(read_view(report / case["images"][key])[1])[y, x]
        shown = re.search(rf"{label} (\S+) (\S+) (\S+)", text).groups()
        assert np.allclose([float(v) for v in shown], values, rtol=2e-3, atol=1e-6), (label, shown, values)
    flip = decode(read_view(report / case["images"]["error_view"])[1])[y, x]
    assert abs(float(re.search(r"FLIP (\S+)", text).group(1)) - flip) < 1e-3
    assert "in mask" in text or "outside mask" in text
    # The same pixel is marked in the other images: a cyan cross in the reference and FLIP canvases.
    for role in ("reference", "error"):
        shot = _shot(viewer.locator(f'canvas[data-role="{role}"]'))
        cyan = (shot[..., 0] < 60) & (shot[..., 1] > 200) & (shot[..., 2] > 230)
        ys, xs = np.nonzero(cyan)
        assert len(xs) > 10, role
        assert abs(xs.mean() / shot.shape[1] - 0.5) < 0.03 and abs(ys.mean() / shot.shape[0] - 0.6) < 0.03


def _column(page, name: str) -> list[str]:
    heads = [h.strip() for h in page.locator("table.matrix thead th").all_text_contents()]
    col = heads.index(name)
    rows = page.locator("table.matrix tbody tr:visible")
    return [rows.nth(i).locator("td").nth(col).get_attribute("data-v") or
            rows.nth(i).locator("td").nth(col).text_content() for i in range(rows.count())]


def test_matrix_sorts_and_filters(page, report):
    cases = json.loads((report / "results.json").read_text())["cases"]
    by_flip = [f"{c['effect']}-{c['variant']}-{c['scene']}-{c['mode']}"
               for c in sorted(cases, key=lambda c: c["metrics"]["flip"])]
    assert _column(page, "case") != by_flip  # run order is not FLIP order, so sorting shows
    flip = page.locator("table.matrix thead th", has_text=re.compile(r"^flip$"))
    flip.click()
    assert _column(page, "case") == by_flip
    assert flip.get_attribute("aria-sort") == "ascending"
    flip.click()
    flips = [float(v) for v in _column(page, "flip")]
    assert flips == sorted((c["metrics"]["flip"] for c in cases), reverse=True)  # (ties keep their order)
    assert flip.get_attribute("aria-sort") == "descending"
    page.locator("input.filter").fill("isolated gtao")
    assert _column(page, "mode") == ["isolated"] and _column(page, "variant") == ["gtao"]
    assert page.locator(".shown").text_content() == f"1 of {len(cases)} cases shown"
    page.locator("input.filter").fill("")
    assert page.locator(".shown").text_content() == f"{len(cases)} of {len(cases)} cases shown"
