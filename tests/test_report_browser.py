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
from fxval.compare import tonemap
from fxval.imageio import write_exr, write_png
from fxval.run import plan, run
from fxval.viewdata import decode, encode_half, read_view, write_view

RES = (192, 108)


OLD_ONLY = ["shading/blinn_phong:max_relmse=1e-12"]  # shading fails in OLD: better since
NEW_ONLY = ["ssao/gtao:max_relmse=1e-12"]  # gtao fails in this run: worse since, and first on the page
DARKER = "ssao-flat-atrium-isolated"  # OLD's realtime of this case is made half as bright (below)


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(f.relative_to(folder)): (f.stat().st_size, f.stat().st_mtime_ns) for f in folder.rglob("*")}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path, dict]:
    """Two real runs of shading (with its interior mask) and two SSAO variants in both modes, small: OLD,
    then this run with ``compare_to=OLD``; OLD's files as they were before this run read them."""
    root = tmp_path_factory.mktemp("browser")
    cache = RenderCache(Path(os.environ.get("FXVAL_CACHE_DIR") or tmp_path_factory.mktemp("cache")))
    specs = plan(["shading"], resolution=RES) + plan(["ssao"], variants=["flat", "gtao"], resolution=RES)
    old = run(specs, root / "old", cache=cache, quiet=True, command="fxval run (OLD)", threshold_options=OLD_ONLY)
    # As if OLD's realtime side had rendered this case half as bright: the two-run view must show OLD's own.
    case = next(c for c in old.cases if c.case_id == DARKER)
    view = root / "old" / case.images["realtime_view"]
    write_view(view, case.images["realtime_view"], decode(read_view(view)[1]) * 0.5)
    before = _tree(root / "old")
    run(specs, root / "report", cache=cache, quiet=True, command="fxval run (browser test)",
        threshold_options=NEW_ONLY, compare_to=root / "old")
    return root / "old", root / "report", before


@pytest.fixture(scope="module")
def report(runs) -> Path:
    return runs[1]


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
    from fxval.browser import open_viewer

    viewer = open_viewer(page, case_id)
    viewer.locator(".toolbar").hover()  # the viewer is the active one (F keys), no pixel is marked
    return viewer


def _shot(locator) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(locator.screenshot())).convert("RGB")).astype(np.float64)


def test_opens_from_disk_without_network(page, report):
    _viewer(page, "ssao-gtao-atrium-isolated")
    banner = page.locator(".banner").text_content()  # the three answers, never one PASS
    assert "unchanged since approved" in banner and "quality: " in banner and not banner.startswith(("PASS", "FAIL"))
    assert page.requests, "the page made no requests at all?"
    assert all(url.startswith(("file://", "data:")) for url in page.requests), page.requests
    cases = json.loads((report / "results.json").read_text())["cases"]
    for case in cases:  # the viewer's data and the FLIP map's thumbnail; the files of the images with --exr
        images = case["images"]
        assert images["thumbnail"].endswith(".png") and (report / images["thumbnail"]).is_file(), images
        assert not {"realtime", "reference", "realtime_png", "reference_png", "error_exr", "error"} & set(images)
        assert images["realtime_view"].startswith("cases/") and images["reference_view"].startswith("references/")


BYTES_PER_CASE_PIXEL = 3.5  # of a case's files and its share of the references', at this resolution


def test_the_report_stays_within_its_size_per_case(report, tmp_path):
    """The cases' and references' files within 3.5 bytes per case and pixel; what the encodings before wrote
    of the same images (half floats in the viewer, half-float EXRs and display PNGs of both sides) was over
    it. (At 640x360 an image compresses better and the default run's 73 cases are 30 MB with the page:
    benchmarks/bench_run.py measures that.)"""
    cases = json.loads((report / "results.json").read_text())["cases"]
    bound = BYTES_PER_CASE_PIXEL * RES[0] * RES[1] * len(cases)
    own = [f for sub in ("cases", "references") for f in (report / sub).rglob("*") if f.is_file()]
    assert sum(f.stat().st_size for f in own) < bound
    before = sum(f.stat().st_size for f in own if not f.name.endswith(".view.js"))  # the thumbnails, the plots
    for view in {case["images"][key] for case in cases for key in ("realtime_view", "reference_view")}:
        image = decode(read_view(report / view)[1])
        write_exr(tmp_path / "image.exr", image, precision="half")
        write_png(tmp_path / "image.png", tonemap(image))
        before += len(encode_half(image)) + (tmp_path / "image.exr").stat().st_size
        before += (tmp_path / "image.png").stat().st_size
    before += sum(len(encode_half(decode(read_view(report / case["images"]["error_view"])[1]))) for case in cases)
    assert before > bound


def test_swipe_slider_moves_the_split(page):
    # ssao/flat is white everywhere; its reference is not: what is left of the split is the reference.
    viewer = _viewer(page, "ssao-flat-atrium-isolated")
    main = viewer.locator('canvas[data-role="main"]')
    before = _shot(main)
    w = before.shape[1]
    slider = viewer.locator("input.swipe")
    slider.scroll_into_view_if_needed()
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


# ---- failures first, the URL, the viewer's display (after tev), the two-run view --------------------------


def _case(report: Path, case_id: str) -> dict:
    cases = json.loads((report / "results.json").read_text())["cases"]
    return next(c for c in cases if f"{c['effect']}-{c['variant']}-{c['scene']}-{c['mode']}" == case_id)


def _data(report: Path, case: dict, key: str) -> np.ndarray:
    """The values the viewer has of one image, from its script."""
    return decode(read_view(report / case["images"][key])[1]).astype(np.float64)


def _srgb_bytes(v: np.ndarray, curve: str = "srgb") -> np.ndarray:
    """report.js's display curve of linear values, as bytes."""
    v = np.asarray(v, dtype=np.float64)
    pos = np.maximum(v, 0.0)
    if curve == "srgb":
        e = np.where(pos <= 0.0031308, 12.92 * pos, 1.055 * pos ** (1 / 2.4) - 0.055)
    else:
        e = pos ** (1 / 2.2)
    return np.where(v > 0, np.round(np.clip(e, 0.0, 1.0) * 255), 0.0)


def _canvas(viewer, role: str) -> np.ndarray:
    """What a canvas shows, pixel for pixel (its CSS size is its size; a screenshot is resampled when
    the canvas lies at a fraction of a pixel)."""
    canvas = viewer.locator(f'canvas[data-role="{role}"]')
    assert canvas.evaluate("c => c.getBoundingClientRect().width === c.width")
    w, h, data = canvas.evaluate("c => [c.width, c.height, Array.from(c.getContext('2d')"
                                 ".getImageData(0, 0, c.width, c.height).data)]")
    return np.array(data, dtype=np.float64).reshape(h, w, 4)[..., :3]


def _shown(viewer, role: str, xs, ys) -> np.ndarray:
    """The colours shown at the centres of image pixels (xs, ys) of a canvas at the fit zoom."""
    fit = float(viewer.get_attribute("data-zoom"))
    shown = _canvas(viewer, role)
    return shown[np.floor((ys + 0.5) * fit).astype(int), np.floor((xs + 0.5) * fit).astype(int)]


def _sample_pixels(n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)  # below the corner labels, every pixel's centre well inside its square
    return rng.integers(0, RES[0], n), rng.integers(RES[1] // 4, RES[1], n)


def test_failures_open_the_page(page, report):
    statuses = page.locator("section.case").evaluate_all("els => els.map(e => e.dataset.status)")
    # gtao fails here; flat, the identity, passes its accuracy bound (AO exactly 1) at any resolution
    assert statuses == ["fail", "fail", "pass", "pass", "pass"]
    opened = page.locator("section.case > details").evaluate_all("els => els.map(e => e.open)")
    assert opened == [True, True, False, False, False]
    headings = page.locator("section.group > h2").all_text_contents()
    assert headings[0].startswith("Failed or could not be computed: 2") and headings[1].startswith("Passed: 3")
    assert _column(page, "result")[:2] == ["FAIL", "FAIL"] and _column(page, "result")[-1] == "PASS"
    passed = page.locator('section.case[data-status="pass"]').last
    assert not passed.locator(".viewer").is_visible()
    page.locator(f'table.matrix a[href="#{passed.get_attribute("id")}"]').first.click()  # a link opens it
    assert passed.locator(".viewer").is_visible()


def test_the_matrix_state_is_in_the_url(page, browser):
    page.locator("input.filter").fill("gtao")
    page.locator("input.only-failing").check()
    flip = page.locator("table.matrix thead th", has_text=re.compile(r"^flip$"))
    flip.click()
    flip.click()  # descending
    seen = _column(page, "case")
    assert len(seen) == 2 and page.locator(".shown").text_content() == "2 of 5 cases shown"
    url = page.url
    assert "q=gtao" in url and "failing=1" in url and "sort=flip" in url and "order=desc" in url
    other = browser.new_page(viewport={"width": 1400, "height": 900})  # the link, opened by someone else
    other.goto(url)
    assert _column(other, "case") == seen
    assert other.locator("input.filter").input_value() == "gtao" and other.locator("input.only-failing").is_checked()
    assert other.locator("table.matrix thead th", has_text=re.compile(r"^flip$")).get_attribute("aria-sort") == "descending"
    other.close()


def test_exposure_offset_keys_and_tonemaps_act_on_the_linear_data(page, report):
    case_id = "shading-blinn_phong-calibration-end_to_end"
    viewer = _viewer(page, case_id)
    viewer.locator('button[data-mode="side"]').click()
    viewer.locator(".toolbar").hover()
    values = _data(report, _case(report, case_id), "realtime_view")
    xs, ys = _sample_pixels()
    for keys, exposure, offset in ((["e"], 0.5, 0.0), (["Shift+E", "Shift+E", "Shift+E"], -1.0, 0.0),
                                   (["o", "o"], -1.0, 0.2), (["Shift+O"], -1.0, 0.1)):
        for key in keys:
            page.keyboard.press(key)
        assert viewer.locator("output.exposure-value").text_content() == f"{exposure:+.2f} EV"
        expected = _srgb_bytes(values[ys, xs] * 2.0 ** exposure + offset)
        assert np.abs(_shown(viewer, "realtime", xs, ys) - expected).max() <= 1, (keys, exposure, offset)
    viewer.locator("select.tonemap").select_option("gamma")
    expected = _srgb_bytes(values[ys, xs] * 0.5 + 0.1, "gamma")
    assert np.abs(_shown(viewer, "realtime", xs, ys) - expected).max() <= 1
    viewer.locator("select.tonemap").select_option("false")
    lut = np.array(json.loads(page.locator("#fxval-lut").text_content()))
    index = np.clip(np.floor((values[ys, xs].mean(axis=-1) * 0.5 + 0.1) * 255.999), 0, 255).astype(int)
    assert np.abs(_shown(viewer, "realtime", xs, ys) - lut[index]).max() <= 1
    page.keyboard.press("r")
    assert viewer.locator("output.exposure-value").text_content() == "+0.00 EV"
    assert viewer.locator("output.offset-value").text_content() == "+0.00"


def test_error_modes(page, report):
    case_id = "ssao-gtao-atrium-isolated"
    viewer = _viewer(page, case_id)
    case = _case(report, case_id)
    ref, rt = _data(report, case, "reference_view"), _data(report, case, "realtime_view")
    d = rt - ref
    xs, ys = _sample_pixels()
    for mode, values in (("absolute", np.abs(d)), ("squared", d * d),
                         ("relative_absolute", np.abs(d) / (ref + 0.01)),
                         ("relative_squared", d * d / (ref * ref + 0.01))):
        viewer.locator("select.error-mode").select_option(mode)
        expected = _srgb_bytes(values[ys, xs])
        assert np.abs(_shown(viewer, "error", xs, ys) - expected).max() <= 1, mode
    viewer.locator("select.error-mode").select_option("signed")
    shown = _shown(viewer, "error", xs, ys)
    mean = d[ys, xs].mean(axis=-1)
    strong = np.abs(mean) > 0.02
    assert (mean[strong] > 0).any() and (mean[strong] < 0).any()  # gtao is too bright in places, too dark in others
    assert np.all((shown[strong, 0] > shown[strong, 2]) == (mean[strong] > 0))  # red: brighter; blue: darker
    assert np.abs(shown[:, [0, 2]].max(axis=-1) - _srgb_bytes(np.abs(mean))).max() <= 1


def test_a_rectangle_gives_mean_min_max_and_histograms(page, report):
    case_id = "shading-blinn_phong-calibration-end_to_end"
    viewer = _viewer(page, case_id)
    viewer.locator('button[data-mode="side"]').click()
    canvas = viewer.locator('canvas[data-role="realtime"]')
    box, fit = canvas.bounding_box(), float(viewer.get_attribute("data-zoom"))
    (x0, y0), (x1, y1) = (40, 30), (120, 80)
    page.keyboard.down("Shift")
    page.mouse.move(box["x"] + (x0 + 0.5) * fit, box["y"] + (y0 + 0.5) * fit)
    page.mouse.down()
    page.mouse.move(box["x"] + (x1 + 0.5) * fit, box["y"] + (y1 + 0.5) * fit, steps=6)
    page.mouse.up()
    page.keyboard.up("Shift")
    stats = viewer.locator(".statistics")
    assert [int(stats.get_attribute(f"data-{k}")) for k in ("x0", "y0", "x1", "y1")] == [x0, y0, x1 + 1, y1 + 1]
    case = _case(report, case_id)
    for name, key in (("reference", "reference_view"), ("realtime", "realtime_view"), ("FLIP", "error_view")):
        values = _data(report, case, key)  # the viewer's data, as fxval.viewdata decodes it
        values = (values[..., None] if values.ndim == 2 else values)[y0:y1 + 1, x0:x1 + 1]
        values = values.reshape(-1, values.shape[-1])
        row = stats.locator(f'tr[data-image="{name}"]')
        mean = np.array(json.loads(row.get_attribute("data-mean")))
        assert np.allclose(mean, values.mean(axis=0), rtol=1e-5, atol=1e-9), name
        printed = np.array([float(v) for v in row.locator("td").nth(1).text_content().split()])
        assert np.allclose(printed, mean, rtol=1.5e-3, atol=1e-6), name
        assert json.loads(row.get_attribute("data-min")) == list(values.min(axis=0))
        assert json.loads(row.get_attribute("data-max")) == list(values.max(axis=0))
        counts = json.loads(row.locator("canvas.histogram").get_attribute("data-counts"))
        assert [sum(c) for c in counts] == [values.shape[0]] * values.shape[-1]
    page.mouse.move(box["x"] - 20, box["y"] - 20)
    shot = _shot(viewer.locator('canvas[data-role="reference"]'))  # the rectangle is drawn in every image
    pink = (shot[..., 0] > 230) & (shot[..., 1] < 110) & (shot[..., 2] > 100) & (shot[..., 2] < 160)
    ys, xs = np.nonzero(pink)
    assert len(xs) > 50 and abs(xs.min() - x0 * fit) <= 2 and abs(xs.max() - (x1 + 1) * fit) <= 2
    page.keyboard.press("Escape")
    assert not stats.is_visible()


def test_pixel_values_printed_in_the_pixels_far_in(page):
    viewer = _viewer(page, "shading-blinn_phong-calibration-end_to_end")
    viewer.locator('button[data-mode="side"]').click()
    canvas = viewer.locator('canvas[data-role="realtime"]')
    box = canvas.bounding_box()
    centre = (box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.6)

    def zoom_to(scale: float) -> np.ndarray:
        while float(viewer.get_attribute("data-zoom")) < scale:
            page.mouse.move(*centre)
            page.mouse.wheel(0, -100)
            page.wait_for_timeout(30)
        viewer.locator(".toolbar").hover()  # no pixel marker
        return _canvas(viewer, "realtime")

    def edges(shown):  # how often a pixel differs from its right neighbour: a square's edge, or text
        return float((np.abs(np.diff(shown, axis=1)).max(axis=-1) > 24).mean())

    below = zoom_to(30)
    assert canvas.get_attribute("data-labelled") == "0"
    assert edges(below) < 1 / 30 + 0.01  # uniform squares, 30 pixels wide
    above = zoom_to(40)
    assert int(canvas.get_attribute("data-labelled")) > 4
    assert edges(above) > 3 * edges(below)  # the squares hold text now
    def white(shown):
        return float((shown.min(axis=-1) > 230).mean())

    assert white(above) > 0.002 and white(above) > 3 * white(below)  # white glyphs, outlined in black


def test_two_run_view_and_since_column(page, runs):
    old, report, before = runs
    assert _tree(old) == before  # OLD was only read
    since = dict(zip(_column(page, "case"), _column(page, "since OLD")))
    assert since["shading-blinn_phong-calibration-end_to_end"] == "better"  # failed in OLD, passes now
    assert since["ssao-gtao-atrium-isolated"] == "worse" and since["ssao-flat-atrium-isolated"] == "same"
    viewer = _viewer(page, DARKER)
    viewer.locator('button[data-mode="runs"]').click()
    viewer.locator(".toolbar").hover()
    lefts = [viewer.locator(f'canvas[data-role="{r}"]').bounding_box()["x"] for r in ("old", "realtime", "reference")]
    assert lefts == sorted(lefts)  # OLD's realtime, this run's, the reference
    case = _case(report, DARKER)
    copy = report / "since" / case["images"]["realtime_view"]
    assert copy.is_file()
    xs, ys = _sample_pixels()
    new = _data(report, case, "realtime_view")[ys, xs]
    old_values = decode(read_view(copy)[1]).astype(np.float64)[ys, xs]
    assert np.allclose(old_values, new * 0.5, rtol=2e-3)
    assert np.abs(_shown(viewer, "old", xs, ys) - _srgb_bytes(old_values)).max() <= 1
    assert np.abs(_shown(viewer, "realtime", xs, ys) - _srgb_bytes(new)).max() <= 1
    assert all(url.startswith((report.as_uri(), "data:")) for url in page.requests), page.requests
