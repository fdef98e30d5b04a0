"""Retake the screenshots of docs/console.md: the real console, served on the demo's sample flight (line, seed 0),
walked through by Debian's headless chromium as an inspector would. Writes docs/images/console-*.png.

    .venv/bin/python -m docs.console_screenshots

A lead account named `demo` signs in (as `iiw demo` makes), triages the first findings from the keyboard, asks
for a second opinion and shows the sign-off state, so every panel has something to show. Takes a few minutes.
"""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

from PIL import Image

from iiw.server.cli_commands import write_sample_flight
from iiw.server.config import Settings
from iiw.server.db import upgrade
from tests.support import LiveServer, ensure_user, ingest_into, launched_chromium, sign_in_page

IMAGES = Path(__file__).parent / "images"
ACCOUNT = "demo"
PATIENT = {"polling": 200, "timeout": 120_000}
SELECTED = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"
NOTE = "Starts at the rivet hole; NDI eddy-current check requested before the next flight."
MAX_BYTES = 300_000


def save(png: bytes, name: str) -> None:
    """Write `png` as docs/images/console-{name}.png, cut to a palette of colours, then scaled down, where it would
    be over MAX_BYTES."""
    path = IMAGES / f"console-{name}.png"
    image = Image.open(io.BytesIO(png)).convert("RGB")
    image.save(path, optimize=True)
    scale = 1.0
    while path.stat().st_size > MAX_BYTES:
        size = (round(image.width * scale), round(image.height * scale))
        smaller = image.resize(size, Image.Resampling.LANCZOS) if scale < 1 else image
        smaller.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
            path, optimize=True
        )
        scale *= 0.85
    print(f"{path}: {Image.open(path).size}, {path.stat().st_size // 1000} kB")


def shoot(page, selector: str, name: str, *, height: int | None = None) -> None:
    """Screenshot the element at `selector`, scrolled to the top of the view; only its first `height` px if given."""
    element = page.locator(selector)
    element.evaluate("e => e.scrollIntoView({ block: 'start' })")
    box = element.bounding_box()
    clip = {**box, "height": min(box["height"], height or box["height"])}
    save(page.screenshot(clip=clip), name)


def main() -> None:
    root = Path(tempfile.mkdtemp(prefix="iiw-screenshots-"))
    recording = write_sample_flight(root / "sample-line-s0", trajectory="line", seed=0, frames=None, layout="native")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8690)
    flight_id = ingest_into(settings, recording)
    with LiveServer(settings) as live, launched_chromium() as browser:
        ensure_user(live.app, name=ACCOUNT, role="lead")
        page = browser.new_page(role=None, viewport={"width": 1440, "height": 900})
        page.goto(f"{live.url}/login")
        page.fill("#login-name", ACCOUNT)
        page.fill("#login-password", "a long passphrase")
        save(page.screenshot(clip={"x": 0, "y": 0, "width": 1440, "height": 420}), "sign-in")
        sign_in_page(page, live.url, name=ACCOUNT)
        page.locator(f"#flights tbody tr[data-flight-id='{flight_id}']").wait_for()
        save(page.screenshot(clip={"x": 0, "y": 0, "width": 1440, "height": 300}), "flight-list")

        page.set_viewport_size({"width": 1600, "height": 1000})
        page.click(f"#flights tbody tr[data-flight-id='{flight_id}'] a")
        with live.http() as http:
            queue = http.get(f"/api/flights/{flight_id}/findings").json()
        page.wait_for_function("n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(queue))
        scene = page.frame_locator("iframe#scene")
        scene.locator("canvas").first.wait_for(timeout=60_000)
        page.wait_for_timeout(4000)  # software WebGL: let the scene draw
        # viser warns that headless chromium draws WebGL in software; an inspector's browser does not say so.
        warning = scene.locator("button[class*='closeButton']")
        if warning.count():
            warning.first.click()
            page.click("#flight-name")  # the keys go to the page again, not to the 3D view
        save(page.screenshot(), "flight-page")  # the whole working screen: queue, frame, 3D view, detail

        # Triage from the keyboard: j selects the first finding, 1 confirms it, j moves on, 6 dismisses the second.
        page.keyboard.press("j")
        page.wait_for_function(SELECTED, arg=queue[0]["id"], **PATIENT)
        page.keyboard.press("1")
        page.keyboard.press("j")
        page.wait_for_function(SELECTED, arg=queue[1]["id"], **PATIENT)
        page.keyboard.press("6")
        page.keyboard.press("j")
        page.wait_for_function(SELECTED, arg=queue[2]["id"], **PATIENT)
        page.locator(f"#findings tbody tr[data-finding-id='{queue[0]['id']}']").click()
        page.wait_for_function(SELECTED, arg=queue[0]["id"], **PATIENT)
        page.keyboard.press("s")  # severity major
        page.wait_for_selector("#review-severities button.chosen[data-severity='major']")
        page.keyboard.press("n")
        page.keyboard.type(NOTE)
        page.keyboard.press("Control+Enter")
        page.wait_for_function("() => document.querySelectorAll('#history tbody tr').length >= 3", **PATIENT)
        page.wait_for_function("() => [...document.querySelectorAll('#crops img')].every(i => i.complete)")
        shoot(page, ".viewer", "frame-viewer")
        shoot(page, ".workspace", "triage", height=900)
        shoot(page, "#review", "review")
        shoot(page, "#history", "history")
        page.wait_for_timeout(3000)  # the 3D view turns to the selected finding
        shoot(page, ".panel.scene", "scene", height=540)

        page.click("#filter-panel > summary")  # the enhancement panel starts collapsed
        page.select_option("#filter-add", "high_frequency_emphasis")
        page.wait_for_function(
            "() => document.getElementById('filter-status').textContent.includes('high frequency emphasis')",
            **PATIENT,
        )
        page.wait_for_function("() => document.getElementById('filter-after').complete")
        shoot(page, "#filter-panel", "enhancement")

        page.keyboard.press("o")
        page.locator("#second-opinions .opinion").first.wait_for(timeout=300_000)
        # Its evidence images load lazily, inside a panel that scrolls and a detail that starts closed, so some never
        # load until opened: give the ones in view a moment instead of waiting for every one.
        page.wait_for_timeout(3000)
        shoot(page, "#second-opinions", "second-opinion", height=620)

        # Sign-off waits for every reported finding's disposition: the head shows what is still unreviewed.
        page.wait_for_function("() => document.getElementById('signoff-state').textContent.length > 0", **PATIENT)
        shoot(page, "#flight-head", "reports")
        page.close()


if __name__ == "__main__":
    main()
