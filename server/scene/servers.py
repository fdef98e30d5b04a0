"""The viser servers of this app, one per flight: started lazily on the first request for a flight's scene,
stopped with the app."""

from __future__ import annotations

import threading
from pathlib import Path

import viser
from sqlalchemy.orm import Session

from iiw.server.models import Flight
from iiw.server.scene.drawing import FlightScene, build_scene, refresh_scene
from iiw.server.scene.reads import DEFAULT_MAX_POINTS, load_scene_content
from iiw.server.scene.viewers import SceneViewers


class SceneServers:
    """The running scenes of this app, by flight id; thread-safe, each started once. Each shows at most
    `max_points` points of its flight's structure (IIW_SCENE_MAX_POINTS)."""

    def __init__(self, *, host: str, first_port: int, max_points: int = DEFAULT_MAX_POINTS):
        self.host = host
        self.first_port = first_port
        self.max_points = max_points
        self._scenes: dict[int, FlightScene] = {}
        self._lock = threading.Lock()

    def open(self, session: Session, *, data_dir: Path, flight: Flight) -> FlightScene:
        """The flight's scene, started on first use."""
        with self._lock:
            scene = self._scenes.get(flight.id)
            if scene is None:
                content = load_scene_content(session, data_dir=data_dir, flight=flight, max_points=self.max_points)
                server = viser.ViserServer(host=self.host, port=self.first_port, label=flight.name, verbose=False)
                viewers = SceneViewers()
                viewers.guard(server)  # at once: the server listens from its construction on
                try:
                    scene = build_scene(server, flight_id=flight.id, content=content, viewers=viewers)
                except Exception:
                    server.stop()
                    raise
                self._scenes[flight.id] = scene
            return scene

    def refresh(self, session: Session, *, data_dir: Path, flight: Flight) -> None:
        """Bring the flight's scene, if it is running, up to date (live sessions call this after each frame)."""
        scene = self._scenes.get(flight.id)
        if scene is not None and flight.status in ("complete", "live"):
            refresh_scene(
                scene, load_scene_content(session, data_dir=data_dir, flight=flight, max_points=self.max_points)
            )

    def running(self, flight_id: int) -> FlightScene | None:
        return self._scenes.get(flight_id)

    def websocket_url(self, scene: FlightScene) -> str:
        """Where the app's proxy reaches a scene's server: a wildcard listen address is reached on loopback."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else ("[::1]" if self.host == "::" else self.host)
        return f"ws://{host}:{scene.port}"

    def stop_all(self) -> None:
        with self._lock:
            scenes, self._scenes = list(self._scenes.values()), {}
        for scene in scenes:
            scene.server.stop()
