"""Paths a recording or a request names stay inside the recording folder or the models folders.

Reproduces the review's findings: a native manifest naming /srv/other/secret.png or ../../secret.png made a flight
serving that file, and the errors told which server paths exist; the TUM reader joined its index names the same
way; a detector's `model` took any server path ("/etc/passwd": not a loadable ONNX model; "~/.ssh/id_rsa": no such
file). Every refusal is worded the same whether or not the outside file exists.
"""

from __future__ import annotations

import io
import json
import shutil
import zipfile
from pathlib import Path

import pytest

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.recordings import open_recording
from tests.support import api_client

SECRET = "secret.png"


@pytest.fixture(scope="module")
def native_recording(tmp_path_factory) -> Path:
    from iiw.server.cli_commands import write_sample_flight

    return write_sample_flight(
        tmp_path_factory.mktemp("paths") / "native", trajectory="line", seed=2, frames=2, layout="native"
    )


@pytest.fixture(scope="module")
def tum_recording(tmp_path_factory) -> Path:
    from iiw.server.cli_commands import write_sample_flight

    return write_sample_flight(
        tmp_path_factory.mktemp("paths") / "tum", trajectory="line", seed=2, frames=2, layout="tum"
    )


def _copy_with_outside_secret(recording: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the recording at tmp_path/srv/rec and a real image at tmp_path/srv/other/secret.png."""
    folder = shutil.copytree(recording, tmp_path / "srv" / "rec")
    secret = tmp_path / "srv" / "other" / SECRET
    secret.parent.mkdir(parents=True)
    shutil.copy(next(recording.rglob("*.png")), secret)
    return folder, secret


def _native_naming(folder: Path, name: str) -> None:
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["frames"][0]["colour"] = name
    (folder / "manifest.json").write_text(json.dumps(manifest))


def _refusal(folder: Path) -> str:
    with pytest.raises(RecordingError) as caught:
        open_recording(folder)
    return caught.value.problem


def test_a_native_manifest_cannot_name_a_file_outside_its_folder(native_recording, tmp_path):
    folder, secret = _copy_with_outside_secret(native_recording, tmp_path)
    problems = {}
    for name in (str(secret), "../other/secret.png", str(secret.with_name("absent.png")), "../other/absent.png"):
        _native_naming(folder, name)
        problems[name] = _refusal(folder)
    # An existing and an absent outside file get the same answer: nothing tells which exists.
    assert problems[str(secret)] == problems[str(secret.with_name("absent.png"))].replace("absent.png", SECRET)
    assert problems["../other/secret.png"] == problems["../other/absent.png"].replace("absent.png", SECRET)
    assert all("relative path inside the recording folder" in p for p in problems.values())
    assert not any("does not exist" in p for p in problems.values())

    link = folder / "colour" / "link.png"
    link.symlink_to(secret)
    _native_naming(folder, "colour/link.png")
    assert "leads outside the recording folder" in _refusal(folder)
    link.unlink()
    link.symlink_to(secret.with_name("absent.png"))
    assert "leads outside the recording folder" in _refusal(folder)


def test_tum_index_files_cannot_name_a_file_outside_the_folder(tum_recording, tmp_path):
    folder, secret = _copy_with_outside_secret(tum_recording, tmp_path)
    index = folder / "rgb.txt"
    lines = index.read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if line and not line.startswith("#"))
    timestamp = lines[first].split()[0]
    for name in ("../other/secret.png", str(secret), "../other/absent.png"):
        lines[first] = f"{timestamp} {name}"
        index.write_text("\n".join(lines) + "\n")
        assert "relative path inside the recording folder" in _refusal(folder)


def test_an_uploaded_manifest_naming_a_server_file_is_refused_without_saying_whether_it_exists(
    migrated_settings, native_recording, tmp_path
):
    secret = tmp_path / "srv" / "other" / SECRET
    secret.parent.mkdir(parents=True)
    shutil.copy(next(native_recording.rglob("*.png")), secret)
    answers = []
    with api_client(migrated_settings, role="lead") as lead:
        for name in (str(secret), "../../../../../../../../" + str(secret).lstrip("/"), "/srv/other/absent.png"):
            buffer = io.BytesIO()
            with zipfile.ZipFile(buffer, "w") as archive:
                for path in sorted(native_recording.rglob("*")):
                    relative = path.relative_to(native_recording).as_posix()
                    if relative == "manifest.json":
                        manifest = json.loads(path.read_text())
                        manifest["frames"][0]["colour"] = name
                        archive.writestr(f"rec/{relative}", json.dumps(manifest))
                    elif path.is_file():
                        archive.write(path, f"rec/{relative}")
            response = lead.post(
                "/api/uploads", content=buffer.getvalue(), headers={"Content-Type": "application/octet-stream"}
            )
            assert response.status_code == 422, response.text
            answers.append(response.json()["detail"].replace(name, "NAME"))
        assert lead.get("/api/flights").json() == []
    assert len(set(answers)) == 1 and "relative path inside the recording folder" in answers[0]
    assert str(tmp_path) not in answers[0] and "exist" not in answers[0]


@pytest.mark.parametrize("model", ["/etc/passwd", "~/.ssh/id_rsa", "../models/crackseg.onnx", "absent.onnx"])
def test_a_detector_model_is_a_known_name_never_a_server_path(ingested, model):
    settings, flight_id = ingested
    with api_client(settings, role="inspector") as inspector:
        preview = inspector.post(
            f"/api/flights/{flight_id}/frames/0/preview",
            json={"detector": {"name": "yolo", "params": {"model": model}}},
        )
        run = inspector.post(f"/api/flights/{flight_id}/runs", json={"detector": "yolo", "params": {"model": model}})
    for response in (preview, run):
        assert response.status_code == 422, response.text
        detail = response.json()["detail"]
        assert "known models: crackseg.onnx, skin_defects_plain.onnx, skin_defects_se.onnx" in detail
        assert "no such file" not in detail and "loadable" not in detail


def test_the_models_dir_setting_adds_the_users_own_models_by_name(ingested, tmp_path):
    from iiw.server.config import Settings

    settings, flight_id = ingested
    own = tmp_path / "own-models"
    own.mkdir()
    shutil.copy(Path(__file__).parents[2] / "pipelines" / "models" / "crackseg.onnx", own / "mine.onnx")
    (tmp_path / "outside.onnx").write_bytes(b"not inside")
    (own / "escape.onnx").symlink_to(tmp_path / "outside.onnx")
    with api_client(Settings(**settings.model_dump() | {"models_dir": own}), role="inspector") as inspector:
        schema = inspector.get("/api/pipelines").json()
        chosen = {"detector": {"name": "crackseg", "params": {"model": "mine.onnx"}}}
        assert inspector.post(f"/api/flights/{flight_id}/frames/0/preview", json=chosen).status_code == 200
        escaped = {"detector": {"name": "crackseg", "params": {"model": "escape.onnx"}}}
        assert inspector.post(f"/api/flights/{flight_id}/frames/0/preview", json=escaped).status_code == 422
    assert "pattern" in json.dumps(schema)
