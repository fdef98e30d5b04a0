"""The enhancement panel in Debian's headless chromium: sliders from the schemas change the preview; a run started
from the console is compared with the ingest run."""

from __future__ import annotations

import json

import pytest

from tests.support import LiveServer, browser_tests

pytestmark = browser_tests
pytest.importorskip("playwright.sync_api")

# A digest of the after image's pixels, drawn on a canvas, so two previews can be told apart.
AFTER_DIGEST = """() => {
  const image = document.getElementById('filter-after');
  if (!image.complete || !image.naturalWidth) return null;
  const canvas = document.createElement('canvas');
  canvas.width = image.naturalWidth; canvas.height = image.naturalHeight;
  const context = canvas.getContext('2d');
  context.drawImage(image, 0, 0);
  const data = context.getImageData(0, 0, canvas.width, canvas.height).data;
  let sum = 0;
  for (let i = 0; i < data.length; i += 7) sum = (sum + data[i] * (i % 251 + 1)) % 1000000007;
  return [image.dataset.version, sum];
}"""


def _open_flight(live: LiveServer, browser, flight_id: int):
    page = browser.new_page(viewport={"width": 1500, "height": 1400})
    # The 3D scene is not under test here; software WebGL would only slow the page down on a busy machine.
    page.route("**/scene**", lambda route: route.abort())
    page.goto(f"{live.url}/flights/{flight_id}")
    page.wait_for_selector("#filter-panel:not([hidden])")
    page.click("#filter-panel > summary")  # the panel starts collapsed
    page.wait_for_selector("#filter-panel[open]")
    return page


def _settled_digest(page, after_version: int):
    page.wait_for_function(
        f"() => Number(document.getElementById('filter-after').dataset.version || 0) > {after_version}"
        " && document.getElementById('filter-after').complete"
    )
    return page.evaluate(AFTER_DIGEST)


def test_dragging_a_generated_slider_changes_the_preview(ingested, browser):
    settings, flight_id = ingested
    with LiveServer(settings) as live:
        page = _open_flight(live, browser, flight_id)
        bodies = []
        page.on("request", lambda r: bodies.append(json.loads(r.post_data)) if r.url.endswith("/preview") else None)
        # Every filter of the registry is offered, stereo ones marked.
        offered = page.eval_on_selector_all("#filter-add option", "os => os.map(o => o.value).filter(Boolean)")
        with live.http() as http:
            catalogue = {e["name"]: e for e in http.get("/api/pipelines").json() if e["kind"] == "filter"}
        assert sorted(offered) == sorted(catalogue)

        version, plain = _settled_digest(page, 0)
        page.select_option("#filter-add", "high_frequency_emphasis")
        step = page.locator(".step[data-filter='high_frequency_emphasis']")
        sliders = step.locator("input[type=range]")
        assert sliders.count() == 3  # gain, low-pass fraction, kernel scale: one per schema field
        gain = step.locator("input[data-param='high_pass_gain']")
        assert (gain.get_attribute("min"), gain.get_attribute("max"), gain.get_attribute("step")) == ("0", "10", "0.1")
        version, emphasised = _settled_digest(page, int(version))
        assert emphasised != plain

        # Drag the gain slider from its left end to its right end with the mouse.
        gain.scroll_into_view_if_needed()
        box = gain.bounding_box(timeout=60_000)
        sent_before = len(bodies)
        page.mouse.move(box["x"] + 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        for fraction in [i / 40 for i in range(41)]:
            page.mouse.move(box["x"] + 2 + fraction * (box["width"] - 4), box["y"] + box["height"] / 2)
        page.mouse.up()
        assert float(gain.input_value()) == 10.0
        page.wait_for_function(
            "() => document.getElementById('filter-status').textContent.includes('high frequency emphasis')"
        )
        page.wait_for_function(f"() => Number(document.getElementById('filter-after').dataset.version) > {version}")
        page.wait_for_timeout(300)
        dragged = bodies[sent_before:]
        assert dragged and dragged[-1]["chain"][0]["params"]["high_pass_gain"] == 10.0
        version, strongest = page.evaluate(AFTER_DIGEST)
        assert strongest not in (plain, emphasised)

        # A burst of slider events faster than the server (20 values in one go): the first is sent, the rest are
        # coalesced into one more request carrying the last value.
        sent_before = len(bodies)
        page.evaluate("""() => {
          const slider = document.querySelector(".step[data-filter='high_frequency_emphasis'] [data-param='kernel_sigma_px']");
          for (let value = 3.5; value <= 13; value += 0.5) {
            slider.value = String(value);
            slider.dispatchEvent(new Event("input", { bubbles: true }));
          }
        }""")
        _settled_digest(page, int(version) + 1)
        page.wait_for_timeout(500)
        burst = [b["chain"][0]["params"]["kernel_sigma_px"] for b in bodies[sent_before:]]
        assert burst == [3.5, 13.0]

        # A stereo filter on a mono flight says why.
        page.select_option("#filter-add", "stereo_emphasis")
        page.wait_for_function(
            "() => document.getElementById('filter-status').textContent.includes('needs a stereo pair')"
        )
        assert "error" in page.get_attribute("#filter-status", "class")

        # Every filter's card has one control per parameter of its schema: a slider with the schema's range and
        # step, or a selector with its options.
        for name, entry in catalogue.items():
            page.select_option("#filter-add", name)
            card = page.locator(f".step[data-filter='{name}']").last
            for key, field in entry["params"]["properties"].items():
                control = card.locator(f"[data-param='{key}']")
                if "enum" in field:
                    options = control.locator("option").evaluate_all("os => os.map(o => o.value)")
                    assert options == field["enum"], (name, key)
                else:
                    bounds = [control.get_attribute(a) for a in ("min", "max", "step")]
                    assert [float(b) for b in bounds] == [field["minimum"], field["maximum"], field["step"]], (
                        name,
                        key,
                    )
            assert card.locator("[data-param]").count() == len(entry["params"]["properties"])


def test_two_runs_are_compared_in_the_console(migrated_settings, tmp_path, browser):
    from iiw.pipelines.recordings import open_recording
    from iiw.server.cli_commands import write_sample_flight
    from iiw.server.db import make_engine, session_factory
    from iiw.server.flights.ingest import ingest_recording

    recording = write_sample_flight(tmp_path / "rec", trajectory="line", seed=0, frames=3, layout="native")
    factory = session_factory(make_engine(migrated_settings.resolved_database_url))
    flight_id = ingest_recording(factory, recording=open_recording(recording), data_dir=migrated_settings.data_dir)
    with LiveServer(migrated_settings) as live:
        page = _open_flight(live, browser, flight_id)
        page.select_option("#filter-add", "high_frequency_emphasis")
        page.select_option("#filter-detector", "baseline")
        page.click("#filter-process")
        page.wait_for_function(
            "() => /Run 2 complete/.test(document.getElementById('run-message').textContent)", timeout=120_000
        )
        page.wait_for_function("() => document.querySelectorAll('#runs tbody tr').length === 2")
        page.click("#runs-compare")
        page.wait_for_selector("#run-comparison:not([hidden])")
        with live.http() as http:
            expected = http.get(f"/api/flights/{flight_id}/runs/compare", params={"base": 1, "other": 2}).json()
            run = http.get(f"/api/flights/{flight_id}/runs/2").json()
        summary = page.inner_text("#run-comparison-summary")
        assert (
            f"{len(expected['matched'])} kept, {len(expected['gained'])} gained, {len(expected['lost'])} lost"
            in summary
        )
        rows = page.locator("#run-comparison tbody tr")
        assert rows.count() == len(expected["gained"]) + len(expected["lost"])
        assert [s["name"] for s in run["pipeline"]["filters"]] == ["high_frequency_emphasis"]
        page.screenshot(path=str(tmp_path / "runs.png"), full_page=True)
