"""Keyboard-only triage of a sample flight with 30+ findings in Debian's chromium, every change checked in the
review history. Writes benchmarks/results/keyboard_triage.json.

    .venv/bin/python -m benchmarks.keyboard_triage

The flight is the line sample (seed 0, 14 frames) ingested with the baseline detector at min_length_px 8, which
flags 37 candidates, real cracks and clutter alike: a realistic queue to work through.
"""

from __future__ import annotations

import json
import tempfile
import time
from datetime import date
from pathlib import Path

from sqlalchemy import select

from benchmarks.machine import machine_description
from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.recordings import open_recording
from iiw.server.cli_commands import write_sample_flight
from iiw.server.config import Settings
from iiw.server.db import make_engine, session_factory, upgrade
from iiw.server.flights.ingest import ingest_recording
from iiw.server.models import Finding, ReviewEvent
from iiw.server.reviews.service import DISPOSITIONS
from tests.support import LiveServer, account_name, ensure_user, launched_chromium, sign_in_page

RESULTS = Path(__file__).parent / "results" / "keyboard_triage.json"
DETECTOR_PARAMS = {"min_length_px": 8}
KEYS = "1672"  # confirmed crack, false alarm, needs NDI, scratch, in turn
PATIENT = {"polling": 100, "timeout": 60000}
SELECTED = "id => document.getElementById('finding-facts').innerText.includes(`F${id} ·`)"


def main() -> None:
    root = Path(tempfile.mkdtemp(prefix="iiw-triage-"))
    recording = write_sample_flight(root / "recording", trajectory="line", seed=0, frames=14, layout="native")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8590)
    engine = make_engine(url)
    flight_id = ingest_recording(
        session_factory(engine),
        recording=open_recording(recording),
        data_dir=settings.data_dir,
        choice=PipelineChoice(params=DETECTOR_PARAMS),
    )
    names = list(DISPOSITIONS)
    with LiveServer(settings) as live, launched_chromium() as browser:
        ensure_user(live.app, name=account_name("inspector"), role="inspector")
        page = browser.new_page(role=None, viewport={"width": 1400, "height": 1000})
        sign_in_page(page, live.url, name=account_name("inspector"))
        page.goto(f"{live.url}/flights/{flight_id}")
        with live.http("inspector") as http:
            queue = http.get(f"/api/flights/{flight_id}/findings").json()
        page.wait_for_function("n => document.querySelectorAll('#findings tbody tr').length === n", arg=len(queue))
        expected, started = {}, time.monotonic()
        page.keyboard.press("j")
        for number, finding in enumerate(queue):
            page.wait_for_function(SELECTED, arg=finding["id"], **PATIENT)
            key = KEYS[number % len(KEYS)]
            expected[finding["id"]] = names[int(key) - 1]
            page.keyboard.press(key)
        last = queue[-1]["id"]
        page.wait_for_function(
            "id => document.querySelector(`#findings tbody tr[data-finding-id='${id}'] .disposition`)"
            ".innerText !== '–'",
            arg=last,
            **PATIENT,
        )
        elapsed = time.monotonic() - started
    with session_factory(engine)() as session:
        findings = {f.id: f for f in session.scalars(select(Finding).where(Finding.flight_id == flight_id))}
        events = session.scalars(select(ReviewEvent).where(ReviewEvent.field == "disposition")).all()
    recorded = {e.finding_id: e.after for e in events}
    result = {
        "machine": machine_description(),
        "date": date.today().isoformat(),
        "findings": len(queue),
        "triaged_from_keyboard": sum(findings[i].disposition == d for i, d in expected.items()),
        "disposition_events": len(events),
        "history_matches": recorded == expected,
        "seconds": round(elapsed, 1),
        "seconds_per_finding": round(elapsed / len(queue), 2),
        "detector_params": DETECTOR_PARAMS,
    }
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
