"""Processing a flight's stored frames on a 2-worker Dask LocalCluster gives the same detections and findings as
processing them in-process, on SQLite and PostgreSQL; frames are read through shared storage (an fsspec URL)."""

from __future__ import annotations

import pickle

import pytest
from sqlalchemy import select

from iiw.pipelines.flight import PipelineChoice
from iiw.server.config import Settings
from iiw.server.db import make_engine, session_factory
from iiw.server.executor.service import DaskExecutor, InProcessExecutor, executor_for, process_chunk
from iiw.server.executor.storage import FrameStorage, StoredFrame
from iiw.server.flights.cameras import camera_model
from iiw.server.models import Detection, Finding, Flight, ProcessingRun
from iiw.server.runs.process import execute_run, start_run

pytestmark = pytest.mark.slow

CHOICE = PipelineChoice(chain=({"name": "clahe", "params": {}},))


def run_contents(session, flight_id: int, number: int) -> dict:
    run = session.scalars(
        select(ProcessingRun).where(ProcessingRun.flight_id == flight_id, ProcessingRun.number == number)
    ).one()
    detections = session.scalars(select(Detection).where(Detection.run_id == run.id)).all()
    findings = session.scalars(select(Finding).where(Finding.run_id == run.id)).all()
    return {
        "status": run.status,
        "frames_done": run.frames_done,
        "detections": sorted(
            (d.frame.index, d.kind, d.x0, d.y0, d.x1, d.y1, d.confidence, d.x, d.y, d.z, d.mask_png) for d in detections
        ),
        "findings": sorted((f.kind, f.x, f.y, f.z, f.length_mm, f.confidence, f.observation_count) for f in findings),
    }


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as local,
        Client(local) as client,
    ):
        yield client


def test_a_two_worker_cluster_finds_the_same_as_in_process(own_flight, cluster):
    from distributed import get_task_stream

    settings, flight_id = own_flight
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)
    here = start_run(factory, flight_ref=flight_id, choice=CHOICE)
    execute_run(factory, started=here, data_dir=settings.data_dir)
    # Workers read the frames through fsspec, as they would from s3:// or a shared mount on other machines.
    storage = FrameStorage(f"file://{settings.data_dir.resolve()}")
    there = start_run(factory, flight_ref=flight_id, choice=CHOICE)
    with get_task_stream(cluster) as tasks:
        execute_run(
            factory,
            started=there,
            data_dir=settings.data_dir,
            executor=DaskExecutor(storage, client=cluster, chunk_frames=1),
        )
    with factory() as session:
        frame_count = session.get(Flight, flight_id).frame_count
        in_process, on_cluster = (
            run_contents(session, flight_id, here.number),
            run_contents(session, flight_id, there.number),
        )
    engine.dispose()
    assert in_process["status"] == on_cluster["status"] == "complete"
    assert in_process["frames_done"] == on_cluster["frames_done"] == frame_count
    assert in_process["detections"] and in_process["findings"]
    assert on_cluster == in_process
    workers = {task["worker"] for task in tasks.data if "process_chunk" in str(task["key"])}
    assert len(workers) == 2, f"the {frame_count} one-frame chunks ran on {workers}"


def _stored_frames(settings, flight_id: int):
    """The flight's stored frames as workers receive them, and its camera."""
    engine = make_engine(settings.resolved_database_url)
    with session_factory(engine)() as session:
        flight = session.get(Flight, flight_id)
        frames = [StoredFrame.of(row) for row in flight.frames]
        camera = camera_model(flight.camera)
    engine.dispose()
    return frames, camera


def test_what_travels_to_a_worker_survives_pickling(own_flight):
    """A real cluster pickles each chunk's arguments and results; in-process threads would not show a failure."""
    settings, flight_id = own_flight
    frames, camera = _stored_frames(settings, flight_id)
    arguments = dict(pipeline=CHOICE.resolve(), camera=camera, storage=FrameStorage(str(settings.data_dir)))
    travelled = pickle.loads(pickle.dumps((frames, arguments)))
    results = process_chunk(travelled[0], **travelled[1])
    expected = list(
        InProcessExecutor(arguments["storage"]).process(frames, pipeline=arguments["pipeline"], camera=camera)
    )
    back = pickle.loads(pickle.dumps(results))
    assert [r.index for r in back] == [f.index for f in frames]
    assert [len(r.detections) for r in back] == [len(r.detections) for r in expected]
    assert [[d.bbox for d in r.detections] for r in back] == [[d.bbox for d in r.detections] for r in expected]


@pytest.mark.parametrize("database_backend", ["sqlite"], indirect=True)
def test_frames_are_read_from_any_fsspec_url(own_flight):
    import fsspec

    settings, flight_id = own_flight
    frames, camera = _stored_frames(settings, flight_id)
    memory = fsspec.filesystem("memory")
    root = f"memory://iiw-test-{flight_id}"
    for frame in frames:
        for relative in (frame.colour_path, frame.depth_path):
            with memory.open(f"{root}/{relative}", "wb") as sink:
                sink.write((settings.data_dir / relative).read_bytes())
    pipeline = CHOICE.resolve()
    local = list(
        InProcessExecutor(FrameStorage(str(settings.data_dir))).process(frames, pipeline=pipeline, camera=camera)
    )
    remote = list(InProcessExecutor(FrameStorage(root)).process(frames, pipeline=pipeline, camera=camera))
    assert [[d.bbox for d in r.detections] for r in remote] == [[d.bbox for d in r.detections] for r in local]
    memory.rm(root, recursive=True)


def test_the_executor_setting_picks_in_process_or_a_scheduler(tmp_path):
    from pydantic import ValidationError

    assert isinstance(executor_for(Settings(data_dir=tmp_path)), InProcessExecutor)
    remote = executor_for(
        Settings(data_dir=tmp_path, executor="dask://scheduler.example:8786", frames_url="s3://inspections/iiw-data")
    )
    assert isinstance(remote, DaskExecutor)
    assert (remote.address, remote.storage.root) == ("scheduler.example:8786", "s3://inspections/iiw-data")
    with pytest.raises(ValidationError, match="executor"):
        Settings(data_dir=tmp_path, executor="spark://somewhere")
