"""Settings, read from the environment with the IIW_ prefix (IIW_DATA_DIR, IIW_DATABASE_URL, ...)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="IIW_", extra="ignore")

    data_dir: Path = Field(Path("./iiw-data"), description="Frames, artefacts and the default SQLite database.")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default: SQLite file in the data dir.")
    host: str = Field("127.0.0.1", description="Address the console listens on.")
    port: int = Field(8000, description="Port of the console.")
    keep_alive_s: int = Field(
        75,
        gt=0,
        description="How long the console keeps an idle HTTP connection open (s). Longer than the pools of clients "
        "and proxies (httpx 5 s, nginx 60 s), so the client always closes first and never sends a request down a "
        "connection the console is closing (a 'connection reset by peer').",
    )
    viser_host: str = Field("127.0.0.1", description="Address the viser 3D scene servers listen on.")
    viser_port: int = Field(8090, description="First port tried for a flight's 3D scene server.")
    secure_cookies: bool | None = Field(
        None,
        description="Send session cookies over HTTPS only; default: yes unless the console listens on loopback.",
    )
    trusted_proxies: list[str] = Field(
        default_factory=list,
        description='Addresses of reverse proxies whose X-Forwarded-For/-Proto are believed, JSON: ["10.0.0.5"] '
        "(default none: the client is the socket's peer).",
    )
    max_body_bytes: int = Field(
        1 << 20, gt=0, description="Largest request body outside uploads and live frames (bytes); more is a 413."
    )
    max_image_pixels: int = Field(
        40_000_000, gt=0, description="Most pixels an incoming image (live frame, uploaded frame) may declare."
    )
    max_chain_steps: int = Field(32, gt=0, description="Most filters in one filter chain.")
    max_runs_per_flight: int = Field(1, gt=0, description="Processing runs one flight may have going at once.")
    live_max_frames_per_s: float = Field(
        60.0, gt=0, description="Most WebSocket messages a live vehicle may send per second (averaged over 2 s)."
    )
    scene_max_points: int = Field(
        200_000,
        gt=0,
        description="Most points of a flight's structure its 3D scene draws; a larger structure is thinned to this "
        "many, one per voxel.",
    )
    scene_max_messages_per_s: float = Field(
        200.0, gt=0, description="Most WebSocket messages one 3D-scene viewer may send per second (over 2 s)."
    )
    login_free_failures: int = Field(
        5, ge=1, description="Failed sign-ins an account (or a client) may have before each next try waits."
    )
    login_max_delay_s: float = Field(
        300.0, gt=0, description="Longest wait between tries after failed sign-ins (the wait doubles up to it)."
    )
    upload_max_bytes: int = Field(4 << 30, gt=0, description="Largest recording archive POST /api/uploads accepts.")
    upload_max_extracted_bytes: int = Field(16 << 30, gt=0, description="Most bytes an uploaded archive may unpack to.")
    upload_max_files: int = Field(200_000, gt=0, description="Most files and folders an uploaded archive may hold.")
    upload_max_ratio: float = Field(
        50.0, gt=1, description="Most an uploaded archive may expand (unpacked / packed size); more is a zip bomb."
    )
    models_dir: Path | None = Field(
        None,
        description="A folder of your own ONNX models, which the yolo and crackseg detectors may then name (besides "
        "the shipped ones in pipelines/models/); a detector never takes a path.",
    )
    executor: str = Field(
        "inprocess",
        pattern=r"^(inprocess|dask://[^/\s]+)$",
        description='Where processing runs frame by frame: "inprocess" or a Dask scheduler, "dask://HOST:8786".',
    )
    frames_url: str | None = Field(
        None,
        description="Shared storage of the data dir's frames for Dask workers: a path or an fsspec URL "
        "(default: the data dir itself, which every worker must then see at the same path).",
    )
    live_queue_frames: int = Field(
        60,
        gt=0,
        le=256,
        description="Live sessions: stored frames waiting for the frame policy (2 s at 30 Hz, about 3 MB each at "
        "848x480); a frame that finds the queue full is stored but not processed, and reported as dropped.",
    )
    live_workers: int = Field(
        2,
        ge=0,
        le=16,
        description="Live sessions: worker processes that process the frames the policy picks, several at once "
        "(0: one at a time in the console's own process).",
    )
    shared_data_dir: Path = Field(
        default_factory=lambda: Path(__file__).resolve().parents[1].parent / "shared" / "data",
        description="Public data sets read by the tests and benchmarks (absent on a user's machine).",
    )

    @property
    def embedded_database(self) -> bool:
        """True when no database URL is configured and IIW keeps its own SQLite file."""
        return self.database_url is None

    @property
    def cookies_secure(self) -> bool:
        """Whether cookies carry the Secure flag: as set, else on unless the console listens on loopback only."""
        if self.secure_cookies is not None:
            return self.secure_cookies
        return self.host not in ("127.0.0.1", "::1", "localhost")

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'iiw.sqlite3').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
