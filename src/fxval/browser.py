"""Headless Chromium for looking at reports: Debian's chromium driven by Playwright (no browser download)."""

from __future__ import annotations

import os
import shutil

from fxval.errors import InputError

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]


def chromium_path() -> str:
    """``FXVAL_CHROMIUM``, else ``chromium`` on PATH; an InputError saying what to install otherwise."""
    path = os.environ.get("FXVAL_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not path:
        raise InputError("no chromium found: install Debian's chromium (scripts/setup-system.sh does) "
                         "or set FXVAL_CHROMIUM to a Chromium executable")
    return path


def launch(playwright):
    """A headless Chromium browser from a ``sync_playwright()`` context."""
    return playwright.chromium.launch(executable_path=chromium_path(), args=ARGS)


def open_viewer(page, case_id: str, *, timeout_ms: int = 30000):
    """The viewer of case ``case_id`` in a report open in ``page``, once its images are loaded: the case's
    section is opened first where it is collapsed (the report opens failed and error cases only)."""
    section = page.locator(f'section.case[id="{case_id}"]')
    if not section.locator("details").evaluate("d => d.open"):
        section.locator("summary").click()
    viewer = section.locator(".viewer")
    viewer.scroll_into_view_if_needed()
    page.wait_for_selector(f'section.case[id="{case_id}"] .viewer[data-state=ready]', timeout=timeout_ms)
    return viewer
