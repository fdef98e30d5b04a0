"""The wheel a user installs, checked from the outside.

It is built from the checkout's files (tracked, and new ones git does not ignore, as a fresh clone of this work
would have them), installed with --no-deps into a fresh venv that sees the project venv's third-party packages but
not the checkout, and then run from a folder outside the checkout: `iiw db upgrade`, `iiw sample-flight`,
`iiw ingest` and `iiw serve` answering its health check and serving the front end.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import time
import venv
import zipfile
from pathlib import Path

import httpx
import pytest

from tests.support import free_port

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
# Checkout folder -> where setup.py's package_dir puts it in the wheel.
FOLDERS = {"server": "iiw/server", "pipelines": "iiw/pipelines", "web": "iiw/web", "alembic": "iiw/migrations"}
GENERIC_NAMES = {"server", "pipelines", "web", "alembic", "migrations"}


def _checkout_files() -> list[str]:
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=REPO,
        check=True,
        capture_output=True,
    ).stdout.decode()
    return [name for name in listed.split("\0") if name and (REPO / name).is_file()]


@pytest.fixture(scope="module")
def checkout_files() -> list[str]:
    return _checkout_files()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory, checkout_files) -> Path:
    """The wheel, built by pip (in build isolation, as a user's pip builds it) from a copy of the checkout."""
    root = tmp_path_factory.mktemp("wheel")
    source = root / "src"
    for name in checkout_files:
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, source / name)
    dist = root / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--wheel-dir", str(dist), str(source)],
        check=True,
        timeout=600,
    )
    (built,) = dist.glob("iiw-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> Path:
    """A fresh venv holding the wheel; the project venv's site-packages is on its path for the dependencies.

    A path line in a .pth file adds that folder without running the .pth files inside it, so the project venv's
    editable hook (which maps iiw.* onto the checkout) stays out."""
    env_dir = tmp_path_factory.mktemp("venv") / "iiw"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--quiet", str(wheel)],
        check=True,
        timeout=300,
    )
    (_site_packages(env_dir) / "project-dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return env_dir


def _site_packages(env_dir: Path) -> Path:
    (found,) = env_dir.glob("lib/python3*/site-packages")
    return found


@pytest.fixture(scope="module")
def outside(tmp_path_factory, installed) -> tuple[Path, dict[str, str]]:
    """A working folder outside the checkout and the environment of a user of the installed wheel."""
    work = tmp_path_factory.mktemp("user")
    environment = {k: v for k, v in os.environ.items() if not k.startswith(("IIW_", "PYTHON", "VIRTUAL_ENV"))}
    environment |= {"IIW_DATA_DIR": str(work / "data"), "PATH": f"{installed / 'bin'}{os.pathsep}{environment['PATH']}"}
    return work, environment


def _iiw(installed: Path, outside, *args: str) -> subprocess.CompletedProcess:
    work, environment = outside
    done = subprocess.run(
        [str(installed / "bin" / "iiw"), *args], cwd=work, env=environment, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, f"iiw {' '.join(args)} exited {done.returncode}:\n{done.stderr}"
    return done


def test_the_wheel_holds_only_iiw_and_every_file_of_its_folders(wheel, checkout_files):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {name.split("/")[0] for name in names} == {"iiw", "iiw-0.1.0.dist-info"}
    expected = {
        f"{FOLDERS[name.split('/')[0]]}/{name.split('/', 1)[1]}"
        for name in checkout_files
        if name.split("/")[0] in FOLDERS and "__pycache__" not in name
    }
    # A checkout file that is not in the wheel (a new data file type, a folder without package-data) is named.
    assert sorted(expected - names) == []
    for shipped in ("iiw/web/index.html", "iiw/migrations/env.py", "iiw/migrations/script.py.mako"):
        assert shipped in names


def test_the_installed_package_finds_its_assets_inside_site_packages(installed, outside):
    work, environment = outside
    site_packages = _site_packages(installed)
    assert not GENERIC_NAMES & {path.name for path in site_packages.iterdir()}
    probe = (
        "import json, iiw.server, iiw.pipelines; from iiw.server.assets import asset_dir; "
        "print(json.dumps({'server': iiw.server.__file__, 'pipelines': iiw.pipelines.__file__, "
        "'web': str(asset_dir('web')), 'migrations': str(asset_dir('migrations'))}))"
    )
    done = subprocess.run(
        [str(installed / "bin" / "python"), "-c", probe], cwd=work, env=environment, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    where = {name: Path(path) for name, path in json.loads(done.stdout).items()}
    for path in where.values():
        assert path.is_relative_to(site_packages / "iiw") and not path.is_relative_to(REPO)
    assert (where["web"] / "index.html").is_file() and (where["migrations"] / "env.py").is_file()


def test_a_session_from_nothing_runs_on_the_installed_wheel(installed, outside):
    work, environment = outside
    _iiw(installed, outside, "db", "upgrade")
    recording = work / "panel"
    assert _iiw(installed, outside, "sample-flight", str(recording), "--frames", "4").stdout.strip() == str(recording)
    ingest = _iiw(installed, outside, "ingest", str(recording))
    flight_id = ingest.stdout.strip().splitlines()[-1]  # stdout's last line is the new flight's id
    assert flight_id.isdigit() and "sample-line-s0: 4 frames" in ingest.stdout + ingest.stderr
    exported = json.loads(_iiw(installed, outside, "findings", flight_id, "--format", "json").stdout)
    assert exported["flight"]["id"] == int(flight_id) and exported["flight"]["name"] == "sample-line-s0"

    port = free_port()
    server = subprocess.Popen(
        [str(installed / "bin" / "iiw"), "serve", "--port", str(port)],
        cwd=work,
        env=environment,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        health = _wait_for_health(f"http://127.0.0.1:{port}", server)
        assert health.status_code == 200 and health.json()["status"] == "ok", health.text
        page = httpx.get(f"http://127.0.0.1:{port}/static/style.css", timeout=10)
        assert page.status_code == 200 and page.text.strip()
    finally:
        server.terminate()
        server.wait(timeout=30)


def _wait_for_health(base: str, server: subprocess.Popen, *, timeout_s: float = 120) -> httpx.Response:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if server.poll() is not None:
            pytest.fail(f"iiw serve exited {server.returncode}:\n{server.stderr.read() if server.stderr else ''}")
        try:
            return httpx.get(f"{base}/api/health", timeout=5)
        except httpx.TransportError:
            time.sleep(0.5)
    pytest.fail(f"iiw serve did not answer {base}/api/health within {timeout_s} s")
