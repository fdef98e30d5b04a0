"""A stored frame, as ingest's workers write it, is exactly what the files hold: a recording's millimetre depth PNG
is stored as it is, and the frame handed on is the files decoded."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from iiw.pipelines.recordings import open_recording
from iiw.server.flights.stored import store_frame, write_frame
from iiw.server.frames.storage import FlightStore, load_colour, load_depth


def test_a_recordings_millimetre_depth_is_stored_byte_for_byte_and_read_back_as_written(tiny_recording, tmp_path):
    recording = open_recording(tiny_recording)
    store = FlightStore(tmp_path, "flights/one")
    source = recording.millimetre_depth_file(1)
    assert source is not None and source.suffix == ".png"
    frame = recording.frame(1)
    encoded = write_frame(store, frame, index=1, exact_depth_png=source.read_bytes())
    written = tmp_path / encoded.images.depth_path
    assert written.read_bytes() == source.read_bytes()
    stored = encoded.decoded()
    assert np.array_equal(stored.depth, load_depth(tmp_path, encoded.images.depth_path))
    assert np.array_equal(stored.depth, frame.depth)  # millimetres in, millimetres out
    assert np.array_equal(stored.colour, load_colour(tmp_path, encoded.images.colour_path))
    assert np.array_equal(encoded.posed().depth, stored.depth) and encoded.posed().index == 1


def test_a_frame_encoded_here_reads_back_as_its_files_decode(tiny_recording, tmp_path):
    frame = open_recording(tiny_recording).frame(0)
    # Depth in tenths of a millimetre: storing rounds it to millimetres, and the stored frame says so.
    finer = replace(frame, depth=(frame.depth + np.float32(0.00037)).astype(np.float32))
    images, stored = store_frame(FlightStore(tmp_path, "flights/two"), finer, index=0)
    from_disk = load_depth(tmp_path, images.depth_path)
    assert np.array_equal(stored.depth, from_disk)
    assert np.abs(from_disk - finer.depth).max() <= 0.0005 and not np.array_equal(from_disk, finer.depth)
    assert np.array_equal(stored.colour, load_colour(tmp_path, images.colour_path))


def test_only_a_millimetre_png_is_stored_as_it_is(tiny_recording):
    recording = open_recording(tiny_recording)
    tenth_mm = replace(recording, camera=replace(recording.camera, depth_scale=10000.0))
    assert tenth_mm.millimetre_depth_file(0) is None
    assert isinstance(recording.millimetre_depth_file(0), Path)
