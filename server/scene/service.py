"""One viser 3D scene per flight: the structure's point cloud, the camera path, frustums and the findings.

Scenes start lazily, once per flight, on the first request for them, and stop with the app.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import viser
import viser.transforms as vtf
from sqlalchemy.orm import Session

from server.errors import Conflict, NotFound
from server.findings.service import list_findings
from server.frames.service import list_frames
from server.frames.storage import FlightStore
from server.models import Flight

FRUSTUM_COUNT = 12
STATUS_COLOURS = {  # RGB, shared with web/style.css's status chips
    "new": (255, 176, 0),
    "confirmed": (229, 57, 53),
    "monitor": (255, 112, 67),
    "repaired": (67, 160, 71),
    "dismissed": (144, 164, 174),
}
UNKNOWN_STATUS_COLOUR = (255, 176, 0)
TRAJECTORY_COLOUR = (66, 165, 245)
FRUSTUM_COLOUR = (120, 144, 156)
VISER_CLIENT_HTML = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


@dataclass(frozen=True)
class Marker:
    """What the scene shows of one finding. position: (3,) metres, world frame."""

    finding_id: int
    kind: str
    confidence: float
    length_mm: float | None
    status: str
    position: tuple[float, float, float]

    def describe(self) -> str:
        length = "not measured" if self.length_mm is None else f"{self.length_mm:.1f} mm"
        x, y, z = self.position
        return (
            f"**Finding F{self.finding_id}** — {self.kind}\n\n"
            f"Confidence {self.confidence:.0%} · length {length} · status *{self.status}*\n\n"
            f"Position x {x:.3f}, y {y:.3f}, z {z:.3f} m"
        )


@dataclass(frozen=True)
class SceneContent:
    """Everything a flight's scene draws.

    points: (N, 3) float32 metres, colours: (N, 3) uint8; camera_to_world: (F, 4, 4) float64 per frame;
    fov_y: vertical field of view in radians; aspect: width / height.
    """

    points: np.ndarray
    colours: np.ndarray
    camera_to_world: np.ndarray
    fov_y: float
    aspect: float
    markers: list[Marker]


def load_scene_content(session: Session, *, data_dir: Path, flight: Flight) -> SceneContent:
    """Read a complete flight's structure.npz, poses, camera and findings; Conflict if it is not ready."""
    if flight.status != "complete" or flight.camera is None:
        raise Conflict(f"flight {flight.name!r} is {flight.status}, so it has no 3D scene yet")
    points, colours = FlightStore(data_dir, flight.artefact_dir).load_structure()
    camera = flight.camera
    camera_to_body = np.asarray(camera.camera_to_body, dtype=np.float64)
    frames = list_frames(session, flight_id=flight.id)
    poses = [np.asarray(f.body_to_world, dtype=np.float64) @ camera_to_body for f in frames]
    markers = [
        Marker(f.id, f.kind, f.confidence, f.length_mm, f.status, (f.x, f.y, f.z))
        for f in list_findings(session, flight_id=flight.id)
    ]
    return SceneContent(
        points=points,
        colours=colours,
        camera_to_world=np.array(poses).reshape(-1, 4, 4),
        fov_y=2.0 * math.atan(camera.height / (2.0 * camera.fy)),
        aspect=camera.width / camera.height,
        markers=markers,
    )


@dataclass
class FlightScene:
    """A running viser server with the handles of what it shows."""

    flight_id: int
    server: viser.ViserServer
    point_cloud: viser.PointCloudHandle
    trajectory: viser.LineSegmentsHandle | None
    frustums: list[viser.CameraFrustumHandle]
    markers: dict[int, viser.IcosphereHandle]
    selection: viser.GuiMarkdownHandle
    view_offset: np.ndarray  # (3,) metres from a looked-at point to the eye, for focusing on a finding
    descriptions: dict[int, str] = field(default_factory=dict)

    @property
    def port(self) -> int:
        return self.server.get_port()

    def select(self, finding_id: int) -> None:
        """Show one finding's facts in the scene's side panel."""
        self.selection.content = self.descriptions[finding_id]

    def focus(self, finding_id: int) -> None:
        """Select a finding and turn every connected viewer's camera to look at it from close by."""
        if finding_id not in self.markers:
            raise NotFound(f"finding {finding_id} is not in the 3D scene of flight {self.flight_id}")
        self.select(finding_id)
        target = np.asarray(self.markers[finding_id].position, dtype=np.float64)
        for client in self.server.get_clients().values():
            # Setting the position drags look_at along with it, so look_at comes second.
            with client.atomic():
                client.camera.position = target + self.view_offset
                client.camera.look_at = target


def build_scene(server: viser.ViserServer, *, flight_id: int, content: SceneContent) -> FlightScene:
    """Add a flight's content to an empty viser server and keep the handles."""
    scale = _scene_scale(content)
    cloud = server.scene.add_point_cloud(
        "/structure", points=content.points.astype(np.float32), colors=content.colours,
        point_size=scale / 400.0, point_shape="rounded", precision="float32",
    )
    positions = content.camera_to_world[:, :3, 3]
    trajectory = None
    if len(positions) >= 2:
        segments = np.stack([positions[:-1], positions[1:]], axis=1)
        trajectory = server.scene.add_line_segments(
            "/trajectory", points=segments, colors=TRAJECTORY_COLOUR, thickness=scale / 500.0,
        )
    step = max(1, math.ceil(len(positions) / FRUSTUM_COUNT))
    frustums = [
        server.scene.add_camera_frustum(
            f"/cameras/frame_{index:06d}", fov=content.fov_y, aspect=content.aspect, scale=scale / 25.0,
            thickness=scale / 1500.0, color=FRUSTUM_COLOUR,
            wxyz=vtf.SO3.from_matrix(pose[:3, :3]).wxyz, position=pose[:3, 3],
        )
        for index, pose in list(enumerate(content.camera_to_world))[::step]
    ]
    selection = server.gui.add_markdown("Click a finding marker to see its details.")
    eye_direction = _aim_initial_camera(server, content)
    scene = FlightScene(flight_id, server, cloud, trajectory, frustums, {}, selection,
                        view_offset=eye_direction * scale / 6.0)
    for marker in content.markers:
        scene.markers[marker.finding_id] = _add_marker(server, marker, scale=scale, on_select=scene.select)
        scene.descriptions[marker.finding_id] = marker.describe()
    return scene


def _add_marker(server: viser.ViserServer, marker: Marker, *, scale: float, on_select) -> viser.IcosphereHandle:
    # Longer cracks get slightly bigger markers so they stand out, capped so none hides the structure.
    growth = 1.0 + min(marker.length_mm or 0.0, 200.0) / 200.0
    handle = server.scene.add_icosphere(
        f"/findings/F{marker.finding_id}", radius=scale / 180.0 * growth,
        color=STATUS_COLOURS.get(marker.status, UNKNOWN_STATUS_COLOUR), position=marker.position,
    )
    server.scene.add_label(
        f"/findings/F{marker.finding_id}/label", f"F{marker.finding_id}", position=(0.0, 0.0, 0.0),
        anchor="bottom-left", font_screen_scale=0.8,
    )

    @handle.on_click
    def _(event: viser.SceneNodePointerEvent) -> None:
        on_select(marker.finding_id)
        event.client.add_notification(
            title=f"Finding F{marker.finding_id}", body=marker.describe().replace("**", "").replace("*", ""),
            auto_close_seconds=6.0, with_close_button=True,
        )

    return handle


def _scene_scale(content: SceneContent) -> float:
    """The diagonal (metres) of what the scene shows, to size points, lines and markers."""
    everything = np.concatenate([content.points.reshape(-1, 3), content.camera_to_world[:, :3, 3]])
    if len(everything) == 0:
        return 1.0
    diagonal = float(np.linalg.norm(everything.max(axis=0) - everything.min(axis=0)))
    return diagonal if diagonal > 0 else 1.0


def _aim_initial_camera(server: viser.ViserServer, content: SceneContent) -> np.ndarray:
    """Look at the structure from behind the recording cameras, with image-up as up, as the inspector saw it.

    Returns the (3,) unit direction from the structure towards that eye (+z without cameras)."""
    if len(content.camera_to_world) == 0:
        return np.array([0.0, 0.0, 1.0])
    target = content.points.mean(axis=0) if len(content.points) else content.camera_to_world[:, :3, 3].mean(axis=0)
    mean_camera = content.camera_to_world[:, :3, 3].mean(axis=0)
    up = -content.camera_to_world[:, :3, 1].mean(axis=0)
    if np.linalg.norm(up) > 1e-6:
        up = up / np.linalg.norm(up)
        server.scene.set_up_direction(tuple(float(v) for v in up))
    server.initial_camera.look_at = tuple(float(v) for v in target)
    server.initial_camera.position = tuple(float(v) for v in target + 1.3 * (mean_camera - target))
    towards_eye = mean_camera - target
    length = np.linalg.norm(towards_eye)
    return towards_eye / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])


class SceneServers:
    """The running scenes of this app, by flight id; thread-safe, each started once."""

    def __init__(self, *, host: str, first_port: int):
        self.host = host
        self.first_port = first_port
        self._scenes: dict[int, FlightScene] = {}
        self._lock = threading.Lock()

    def open(self, session: Session, *, data_dir: Path, flight: Flight) -> FlightScene:
        """The flight's scene, started on first use."""
        with self._lock:
            scene = self._scenes.get(flight.id)
            if scene is None:
                content = load_scene_content(session, data_dir=data_dir, flight=flight)
                server = viser.ViserServer(host=self.host, port=self.first_port, label=flight.name, verbose=False)
                try:
                    scene = build_scene(server, flight_id=flight.id, content=content)
                except Exception:
                    server.stop()
                    raise
                self._scenes[flight.id] = scene
            return scene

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
