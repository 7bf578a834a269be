#!/usr/bin/env python3
"""Screenshots of a report, as a person sees it: `scripts/report_screenshots.py REPORT_DIR OUT_DIR`.

Opens REPORT_DIR/index.html in headless Chromium (fxval.browser) and saves, into OUT_DIR:
summary.png (the top of the page, matrix sorted by FLIP), swipe.png, flip.png and side_zoomed.png (the
viewer of the first case whose FLIP is highest, in each mode; zoomed in and +1 EV for the last),
effect_chart.png (the quality-against-cost section of the effect with the most variants).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path


def main(report: Path, out: Path) -> None:
    import json

    from playwright.sync_api import sync_playwright

    from fxval.browser import launch, open_viewer

    out.mkdir(parents=True, exist_ok=True)
    cases = json.loads((report / "results.json").read_text())["cases"]
    worst = max(cases, key=lambda c: c["metrics"]["flip"] if c["effect"] != "ssao" else 0.0)
    case_id = "-".join(worst[k] for k in ("effect", "variant", "scene", "mode"))
    variants: dict[str, set] = {}
    for c in cases:
        variants.setdefault(c["effect"], set()).add(c["variant"])
    charted = max(variants, key=lambda e: len(variants[e]))
    with sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport={"width": 1500, "height": 950})
        page.goto((report / "index.html").as_uri())
        page.locator("table.matrix thead th", has_text=re.compile(r"^flip$")).click()
        page.screenshot(path=str(out / "summary.png"))
        viewer = open_viewer(page, case_id, timeout_ms=60000)
        main_canvas = viewer.locator('canvas[data-role="main"]')
        box = main_canvas.bounding_box()
        page.mouse.move(box["x"] + box["width"] * 0.45, box["y"] + box["height"] * 0.55)
        viewer.screenshot(path=str(out / "swipe.png"))
        page.keyboard.press("f")
        page.keyboard.press("f")
        viewer.screenshot(path=str(out / "flip.png"))
        viewer.locator('button[data-mode="side"]').click()
        ref = viewer.locator('canvas[data-role="reference"]').bounding_box()
        page.mouse.move(ref["x"] + ref["width"] * 0.5, ref["y"] + ref["height"] * 0.5)
        page.mouse.wheel(0, -300)
        page.mouse.wheel(0, -300)
        viewer.locator("input.exposure").focus()
        for _ in range(4):
            page.keyboard.press("ArrowRight")
        page.mouse.move(ref["x"] + ref["width"] * 0.52, ref["y"] + ref["height"] * 0.5)
        viewer.screenshot(path=str(out / "side_zoomed.png"))
        page.locator(f'section.effect[id="effect-{charted}"]').screenshot(path=str(out / "effect_chart.png"))
        browser.close()
    print(f"screenshots of {case_id} in {out}")


def fail(message: str) -> None:
    print(f"report_screenshots: {message}", file=sys.stderr)
    sys.exit(2)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        fail("usage: scripts/report_screenshots.py REPORT_DIR OUT_DIR")
    from fxval.errors import InputError

    report_dir = Path(sys.argv[1]).resolve()
    if not (report_dir / "results.json").is_file():
        fail(f"{report_dir}: no results.json here; give the folder of an `fxval run` (e.g. reports/latest)")
    try:
        main(report_dir, Path(sys.argv[2]))
    except InputError as err:
        fail(str(err))
