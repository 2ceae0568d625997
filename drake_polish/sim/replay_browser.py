"""A Meshcat replay (the self-contained HTML `simulate --meshcat-html` writes) opened in
headless Chromium: screenshots at animation times, and the page's JavaScript errors.

Drives the system's Chromium (Debian's `chromium`, or $CHROMIUM) through playwright (the
`browser` extra; no browser download). Used by tests/cli/test_replay_browser.py (the replay
plays, shows the contact) and examples/curved_part.py (the README's curved-part picture).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

VIEW = {"width": 1200, "height": 800}
# swiftshader: WebGL in software, on a machine without a GPU or display
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def find_chromium() -> str | None:
    """$CHROMIUM, or chromium / chromium-browser on PATH; None without one."""
    return os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


def render(html, times, chromium: str, view: dict = VIEW) -> tuple[dict, list[str]]:
    """{t: screenshot PNG bytes} of the replay paused at each animation time t (s; past its
    end: its last frame), and the JavaScript errors (uncaught exceptions and console errors)
    the page logged."""
    from playwright.sync_api import sync_playwright  # the optional `browser` extra

    errors, shots = [], {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS, timeout=60_000)
        try:
            page = browser.new_page(viewport=view)
            page.on("pageerror", lambda err: errors.append(f"uncaught: {err}"))
            page.on("console", lambda msg: errors.append(f"console: {msg.text}") if msg.type == "error" else None)
            page.goto(Path(html).resolve().as_uri(), wait_until="load", timeout=60_000)
            # every scene message (fetch of a data: URL) handled, the animation among them
            page.wait_for_load_state("networkidle", timeout=60_000)
            page.wait_for_function("typeof viewer !== 'undefined' && viewer.animator.duration > 0", timeout=60_000)
            duration = page.evaluate("viewer.animator.duration")
            for t in times:
                page.evaluate(f"viewer.animator.pause(); viewer.animator.seek({min(t, duration)});")
                # two animation frames: the scene re-rendered after the seek
                page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
                shots[t] = page.screenshot()
        finally:
            browser.close()
    return shots, errors
