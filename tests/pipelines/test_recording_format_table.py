"""The one table of recording formats: each layout it writes is recognised as its own format again, the command
line offers exactly its names, and staging never leaves half a recording behind."""

from __future__ import annotations

import argparse

import pytest

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.recordings import FORMATS, detect_format, open_recording, write_recording
from iiw.pipelines.recordings.formats import LAYOUTS
from iiw.pipelines.recordings.staging import staged
from iiw.pipelines.sample import generate_flight
from iiw.pipelines.sample.options import RenderOptions
from iiw.server.cli import _parser

# Which format each written layout is, as docs/flight-format.md describes them.
FORMAT_OF_LAYOUT = {
    "native": "native",
    "tum": "tum",
    "ros1": "rosbag",
    "ros2": "rosbag",
    "ros2-mcap": "rosbag",
    "realsense-bag": "realsense",
    "realsense-db3": "realsense",
    "stereo": "stereo",
    "video": "video",
}
SUFFIX = {"ros1": ".bag", "realsense-bag": ".bag", "realsense-db3": ".db3", "video": ".mp4"}


@pytest.mark.slow
def test_every_layout_is_read_back_as_its_own_format(tmp_path):
    assert set(LAYOUTS) == set(FORMAT_OF_LAYOUT)
    flight = generate_flight(trajectory="line", seed=0, frames=2, options=RenderOptions(stereo_baseline_m=0.1))
    for layout, expected in FORMAT_OF_LAYOUT.items():
        out = flight.write(tmp_path / f"{layout}{SUFFIX.get(layout, '')}", layout=layout)
        assert detect_format(out) == expected, layout
        recording = open_recording(out)
        assert recording.format == expected and recording.frame_count == 2, layout


def test_the_command_line_offers_the_table_names():
    commands = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction)).choices

    def format_choices(command: str) -> set[str]:
        return set(next(o for o in commands[command]._actions if "--format" in o.option_strings).choices)

    reading = {"auto", "native", "tum", "rosbag", "realsense", "stereo", "video"}
    assert format_choices("ingest") == format_choices("stream") == reading == {"auto", *FORMATS}
    assert format_choices("sample-flight") == set(FORMAT_OF_LAYOUT)


def test_an_unknown_format_or_layout_is_named(tmp_path):
    with pytest.raises(RecordingError, match=r"unknown format 'orc'; expected 'auto', 'native', 'tum'"):
        open_recording(tmp_path, format="orc")
    with pytest.raises(RecordingError, match=r"unknown layout 'orc'; expected one of native, tum"):
        write_recording(tmp_path / "x", layout="orc", camera=None, frames=[])


def test_a_failed_write_leaves_nothing_and_an_empty_folder_is_filled(tmp_path):
    out = tmp_path / "rec"
    with pytest.raises(RuntimeError), staged(out, folder=True) as staging:
        (staging / "half.txt").write_text("half")
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    out.mkdir()
    with staged(out, folder=True) as staging:
        (staging / "whole.txt").write_text("whole")
    assert [p.name for p in tmp_path.iterdir()] == ["rec"] and (out / "whole.txt").read_text() == "whole"
    with pytest.raises(RecordingError, match="already exists and is not empty"), staged(out, folder=True):
        pass
    with pytest.raises(RecordingError, match="already exists; write the recording to a new path"):
        with staged(out, folder=False):
            pass
    with staged(tmp_path / "one.mp4", folder=False) as staging:
        assert not staging.exists()
        staging.write_bytes(b"v")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.mp4", "rec"]
