"""A stored frame, as ingest's workers write it, is exactly what the files hold: a recording's millimetre depth PNG
is stored as it is, and the frame handed on is the files decoded."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from iiw.pipelines.recordings import open_recording
from iiw.server.flights.stored import write_frame
from iiw.server.frames.storage import FlightStore, load_colour, load_depth


def test_a_recordings_millimetre_depth_is_stored_byte_for_byte_and_read_back_as_written(tiny_recording, tmp_path):
    recording = open_recording(tiny_recording)
    store = FlightStore(tmp_path, "flights/one")
    source = recording.sources[1]
    exact = source.millimetre_depth(camera=recording.camera)
    assert exact is not None and source.depth is not None and exact.png == source.depth.read_bytes()
    assert exact.millimetres.dtype == np.uint16
    frame = recording.frame(1)
    assert np.array_equal(exact.millimetres.astype(np.float32) / np.float32(1000.0), frame.depth)
    # Ingest's workers decode the colour image only and take the depth as it is in the file.
    colour_only = source.decode(1, camera=recording.camera, with_depth=False)
    assert colour_only.depth is None and np.array_equal(colour_only.colour, frame.colour)
    encoded = write_frame(store, colour_only, index=1, exact_depth=exact)
    written = tmp_path / encoded.images.depth_path
    assert written.read_bytes() == exact.png
    stored = encoded.decoded()
    assert np.array_equal(stored.depth, load_depth(tmp_path, encoded.images.depth_path))
    assert np.array_equal(stored.depth, frame.depth)  # millimetres in, millimetres out
    assert np.array_equal(stored.colour, load_colour(tmp_path, encoded.images.colour_path))
    assert np.array_equal(encoded.posed().depth, stored.depth) and encoded.posed().index == 1


def test_a_frame_encoded_here_reads_back_as_its_files_decode(tiny_recording, tmp_path):
    frame = open_recording(tiny_recording).frame(0)
    # Depth in tenths of a millimetre: storing rounds it to millimetres, and the stored frame says so.
    finer = replace(frame, depth=(frame.depth + np.float32(0.00037)).astype(np.float32))
    encoded = write_frame(FlightStore(tmp_path, "flights/two"), finer, index=0)
    images, stored = encoded.images, encoded.decoded()
    from_disk = load_depth(tmp_path, images.depth_path)
    assert np.array_equal(stored.depth, from_disk)
    assert np.abs(from_disk - finer.depth).max() <= 0.0005 and not np.array_equal(from_disk, finer.depth)
    assert np.array_equal(stored.colour, load_colour(tmp_path, images.colour_path))


def test_only_a_millimetre_png_is_stored_as_it_is(tiny_recording):
    recording = open_recording(tiny_recording)
    source = recording.sources[0]
    assert source.millimetre_depth(camera=replace(recording.camera, depth_scale=10000.0)) is None
    assert source.millimetre_depth(camera=recording.camera) is not None
