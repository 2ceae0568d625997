"""The Meshcat replay (`simulate --meshcat-html`) opened in a real browser: headless Chromium
(Debian's `chromium`, driven by playwright without a browser download of its own) loads the
self-contained HTML, no JavaScript error is logged, the recorded animation is there, and
screenshots at its first and last frame show the arm, the tool on the plate (the camera opens
on the contact: closed_loop.aim_replay_camera) and differ (the tool moved).

Without chromium or playwright the test is skipped, unless DRAKE_POLISH_REQUIRE_BROWSER=1
(.ci/run and `make check-browser` set it, so there a missing browser fails).
DRAKE_POLISH_REPLAY_PNG=FILE also saves the first frame's screenshot there (`make
check-browser` writes docs/replay.png, the README's picture).
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pytest

from drake_polish.cli import main
from drake_polish.sim.replay_browser import VIEW, find_chromium, render

pytestmark = pytest.mark.slow  # a demonstration, a closed-loop second and a browser


def _browser_or_skip():
    required = os.environ.get("DRAKE_POLISH_REQUIRE_BROWSER") == "1"
    exe = find_chromium()
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        if required:
            pytest.fail("playwright is not installed (pip install -e '.[browser]')")
        pytest.skip("playwright is not installed (pip install -e '.[browser]')")
    if exe is None:
        if required:
            pytest.fail("no chromium on PATH (apt-get install chromium)")
        pytest.skip("no chromium on PATH (apt-get install chromium)")
    return exe


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("replay")
    skill = tmp / "skill"
    assert main(["demonstrate", "--duration", "2", "--out", str(skill), "--no-progress"]) == 0
    html = tmp / "replay.html"
    assert (
        main(
            [
                "simulate",
                "--skill",
                str(skill),
                "--duration",
                "1.0",
                "--out",
                str(tmp / "run"),
                "--meshcat-html",
                str(html),
                "--no-progress",
            ]
        )
        == 0
    )
    return html


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def masks(img: np.ndarray) -> dict[str, np.ndarray]:
    """The scene's parts by colour: the UR arm's blue joint housings, the black of the tool's
    spindle (and of the arm's base ring; the table's legs are dark grey), the table's brown
    (lit top and shaded sides), and the plate (light grey inside the table's rows, between
    brown: the background is light grey too)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    blue = (b > r + 40) & (b > 100)
    black = img.max(axis=-1) < 15
    brown = (r > 60) & (r > g + 25) & (g > b + 15)
    light = (img.min(axis=-1) > 190) & (img.max(axis=-1) - img.min(axis=-1) < 25)
    cols = np.arange(img.shape[1])
    left = np.where(brown, cols, img.shape[1]).min(axis=1, keepdims=True)
    right = np.where(brown, cols, -1).max(axis=1, keepdims=True)
    plate = light & (cols > left) & (cols < right)
    return {"arm": blue, "tool": black, "table": brown, "plate": plate}


def test_replay_in_chromium_shows_the_contact_and_moves(replay):
    chromium = _browser_or_skip()
    shots, errors = render(replay, (0.0, 1.0), chromium)
    assert errors == [], errors
    first, last = _pixels(shots[0.0]), _pixels(shots[1.0])
    assert first.shape == (VIEW["height"], VIEW["width"], 3)
    out = os.environ.get("DRAKE_POLISH_REPLAY_PNG")
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_bytes(shots[0.0])
    # not blank: many colours, a real spread
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 500 and first.std() > 20
    parts = masks(first)
    share = {k: round(float(m.mean()), 4) for k, m in parts.items()}
    # the arm, the tool, the table and the plate on it, each a visible part of the view
    # (measured: arm 0.018, tool 0.009, table 0.059, plate 0.008 of the 1200 x 800 pixels)
    assert share["arm"] > 0.006 and share["tool"] > 0.003 and share["table"] > 0.02 and share["plate"] > 0.003, share
    # the camera opens on the contact: the plate in the middle of the view and the tool's
    # spindle standing on it (black pixels over the plate's columns, down to its top)
    H, W = VIEW["height"], VIEW["width"]
    py, px = np.nonzero(parts["plate"])
    assert 0.3 < px.mean() / W < 0.7 and 0.3 < py.mean() / H < 0.7, (px.mean() / W, py.mean() / H)
    ty, tx = np.nonzero(parts["tool"])
    over = (tx > px.min()) & (tx < px.max()) & (ty > py.min() - 0.1 * H) & (ty <= py.max())
    assert over.sum() > 300, over.sum()
    # the animation plays: the arm and tool moved between its first and last frame
    changed = np.abs(first - last).max(axis=-1) > 30
    assert changed.mean() > 0.002, changed.mean()
