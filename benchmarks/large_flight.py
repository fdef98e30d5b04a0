"""A 10,000-frame flight with 1,000 findings in the console and its 3D scene, in Debian's chromium: time from opening
the flight's page to its queue's first page, its timeline and its 3D scene drawn, the scene's frame time, and the
latency of the paged API. Writes benchmarks/results/large_flight.json.

    .venv/bin/python -m benchmarks.large_flight [--frames 10000] [--findings 1000]

The flight is written straight into the database (tests/large_flight.py: 30 frames/s over a 33 m panel, a
structure cloud of ~930,000 points); the detector is not what is measured. "Scene ready" is when the viser client
in the page has drawn a frame holding every marker: the time until its first render answers (viser's get_render,
which the client handles after every scene message before it). The frame time is the median of further renders.
The page is opened --opens times, each on a scene started afresh; each figure is the median over the opens, and
the times are listed open by open.
The console runs in this process (uvicorn in a thread) on SQLite; chromium draws WebGL in software (no GPU), so
the scene's times grow with whatever else the machine runs: the results record its load average, and the CPU
time chromium spent (its GPU process draws the WebGL), which other work on the machine changes far less: to open
the page and draw the scene, and a second of an idle scene (viser redraws once a second).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from datetime import date
from pathlib import Path

import psutil

from benchmarks.machine import machine_description
from iiw.server.config import Settings
from iiw.server.db import upgrade
from tests.large_flight import LARGE_FINDINGS, LARGE_FRAMES, make_large_flight
from tests.support import LiveServer, launched_chromium, wait_for

RESULTS = Path(__file__).parent / "results" / "large_flight.json"
VIEWPORT = {"width": 1600, "height": 1000}
PATIENT = {"polling": 50, "timeout": 120_000}
API_REPEATS = 15
RENDERS = 5
IDLE_S = 10.0  # how long the idle scene's CPU use is averaged over
# Software WebGL's times swing with the machine's state (one run's five opens of the same scene took 6.1-7.8 s),
# so the page is opened several times and the median reported beside every value.
OPENS = 5
QUEUE_PAGE = 100  # web/js/queue.js PAGE


def median_ms(call, repeats: int = API_REPEATS) -> float:
    """The median wall time of `call()`, milliseconds, after one warm-up call."""
    call()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append((time.perf_counter() - started) * 1000.0)
    return round(statistics.median(times), 1)


def api_latencies(live: LiveServer, flight_id: int, *, findings: int, frames: int) -> dict[str, float]:
    """Median milliseconds of the calls the console makes on opening a long flight, and of a late page."""
    base = f"/api/flights/{flight_id}"

    def calls(http):
        last_findings, last_frames = max(0, findings - QUEUE_PAGE), max(0, frames - 200)
        return {
            "flight": lambda: http.get(base).raise_for_status(),
            f"findings page of {QUEUE_PAGE}, first": lambda: http.get(
                f"{base}/findings", params={"limit": QUEUE_PAGE}
            ).raise_for_status(),
            f"findings page of {QUEUE_PAGE}, last": lambda: http.get(
                f"{base}/findings", params={"limit": QUEUE_PAGE, "offset": last_findings}
            ).raise_for_status(),
            "findings, default page (1000)": lambda: http.get(f"{base}/findings").raise_for_status(),
            "frame timeline": lambda: http.get(f"{base}/frames/timeline").raise_for_status(),
            "frames page of 200, last": lambda: http.get(
                f"{base}/frames", params={"limit": 200, "offset": last_frames}
            ).raise_for_status(),
        }

    with live.http() as http:
        return {name: median_ms(call) for name, call in calls(http).items()}


def browser_cpu_s() -> float:
    """CPU seconds (user and system) this process's chromium processes have used so far, the live ones."""
    used = 0.0
    for process in psutil.Process().children(recursive=True):
        try:
            if process.name() == "chromium":
                times = process.cpu_times()
                used += times.user + times.system
        except psutil.Error:
            continue  # gone meanwhile
    return used


def open_in_console(live: LiveServer, browser, flight_id: int, *, findings: int) -> dict[str, float]:
    """Seconds from navigating to the flight's page to its parts shown; the scene's frame time in milliseconds."""
    page = browser.new_page(viewport=VIEWPORT)
    cpu_before = browser_cpu_s()
    started = time.perf_counter()
    page.goto(f"{live.url}/flights/{flight_id}")
    first_page = min(QUEUE_PAGE, findings)
    page.wait_for_function(
        "n => document.querySelectorAll('#findings tbody tr').length === n", arg=first_page, **PATIENT
    )
    queue_s = time.perf_counter() - started
    page.wait_for_function("() => document.querySelectorAll('#timeline .tick').length > 0", **PATIENT)
    page.wait_for_function("() => document.getElementById('frame-label').innerText.includes('/')", **PATIENT)
    timeline_s = time.perf_counter() - started
    scene = wait_for(lambda: live.app.state.scenes.running(flight_id), timeout_s=120, what="the scene to start")
    view = wait_for(lambda: next(iter(scene.views.values()), None), timeout_s=120, what="the page's 3D viewer")
    wait_for(
        lambda: view.markers is not None and len(view.markers.batched_positions) == findings,
        timeout_s=120,
        what="every marker sent",
    )
    view.client.get_render(height=480, width=640, timeout=120)
    scene_s = time.perf_counter() - started
    scene_cpu_s = browser_cpu_s() - cpu_before
    idle_from = browser_cpu_s()
    time.sleep(IDLE_S)
    idle_cores = (browser_cpu_s() - idle_from) / IDLE_S
    renders = []
    for _ in range(RENDERS):
        before = time.perf_counter()
        view.client.get_render(height=480, width=640, timeout=60)
        renders.append((time.perf_counter() - before) * 1000.0)
    rows = page.locator("#findings tbody tr").count()
    page.locator(".table-scroll").first.evaluate("box => { box.scrollTop = box.scrollHeight; }")
    before = time.perf_counter()
    page.wait_for_function("n => document.querySelectorAll('#findings tbody tr').length > n", arg=rows, **PATIENT)
    more_s = time.perf_counter() - before
    page.close()
    return {
        "first queue page shown (s)": round(queue_s, 2),
        "timeline and first frame shown (s)": round(timeline_s, 2),
        "3D scene drawn with every marker (s)": round(scene_s, 2),
        "3D scene render round trip, median (ms)": round(statistics.median(renders), 1),
        "chromium CPU from opening to the scene drawn (s)": round(scene_cpu_s, 1),
        "chromium CPU while the scene is idle (cores)": round(idle_cores, 2),
        "next queue page on scrolling to the end (s)": round(more_s, 2),
        "scene points": int(len(scene.point_cloud.points)),
        "scene markers": len(view.shown_ids),
    }


def summarise_opens(opens: list[dict[str, float]]) -> dict:
    """The median of each figure over the opens, and each time-to-shown figure's every value (seconds, in order)."""
    summary: dict = {name: round(statistics.median(o[name] for o in opens), 2) for name in opens[0]}
    summary["opens"] = len(opens)
    summary["each open (s)"] = {name: [o[name] for o in opens] for name in opens[0] if name.endswith("(s)")}
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=LARGE_FRAMES)
    parser.add_argument("--findings", type=int, default=LARGE_FINDINGS)
    parser.add_argument("--opens", type=int, default=OPENS, help=f"times the page is opened (default {OPENS})")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    root = Path(tempfile.mkdtemp(prefix="iiw-large-"))
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8690)
    started = time.perf_counter()
    flight = make_large_flight(settings, frames=args.frames, findings=args.findings)
    written_s = time.perf_counter() - started
    with LiveServer(settings) as live, launched_chromium() as browser:
        opens = []
        for _ in range(args.opens):
            live.app.state.scenes.stop_all()  # each open starts the scene afresh, as the flight's first viewer does
            opens.append(open_in_console(live, browser, flight.flight_id, findings=flight.findings))
        console = summarise_opens(opens)
        latencies = api_latencies(live, flight.flight_id, findings=flight.findings, frames=flight.frames)
    result = {
        "machine": machine_description(),
        "date": date.today().isoformat(),
        # Other work on the machine slows software WebGL most: the 1-minute load average before and after the run.
        "load average": [round(load_before, 1), round(os.getloadavg()[0], 1)],
        "flight": {
            "frames": flight.frames,
            "findings": flight.findings,
            "structure points stored": flight.structure_points,
            "written in (s)": round(written_s, 1),
        },
        "console (chromium, software WebGL)": console,
        "API latency, median of 15 (ms)": latencies,
    }
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
