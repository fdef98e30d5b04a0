"""Drawing a flight's scene on a viser server: the structure's points, the camera path, frustums, finding markers
and the side panel's filters; and redrawing it as a live flight changes."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field, replace

import numpy as np
import viser
import viser.transforms as vtf

from iiw.server.errors import NotFound
from iiw.server.scene.reads import Marker, SceneContent
from iiw.server.scene.viewers import SceneViewers

FRUSTUM_COUNT = 12
STATUS_COLOURS = {  # RGB, shared with web/style.css's status chips (server/reviews/service.py: STATUSES)
    "new": (255, 176, 0),
    "confirmed": (229, 57, 53),
    "follow-up": (142, 36, 170),
    "defect": (255, 112, 67),
    "cosmetic": (38, 166, 154),
    "dismissed": (144, 164, 174),
}
RIVET_COLOUR = (96, 125, 139)
UNKNOWN_STATUS_COLOUR = (255, 176, 0)
TRAJECTORY_COLOUR = (66, 165, 245)
STRUCTURE_MODEL_COLOUR = (176, 190, 197)
FRUSTUM_COLOUR = (120, 144, 156)


@dataclass
class MarkerFilter:
    """Which markers the scene shows: statuses and classes ticked, at least this confident."""

    statuses: set[str]
    kinds: set[str]
    min_confidence: float = 0.0

    def shows(self, marker: Marker) -> bool:
        return marker.status in self.statuses and marker.kind in self.kinds and marker.confidence >= self.min_confidence


@dataclass
class FlightScene:
    """A running viser server with the handles of what it shows. `viewers` knows whose each connected client is
    and what each user last clicked in the 3D view, for that user's page to follow."""

    flight_id: int
    server: viser.ViserServer
    point_cloud: viser.PointCloudHandle
    trajectory: viser.LineSegmentsHandle | None
    frustums: list[viser.CameraFrustumHandle]
    markers: dict[int, viser.IcosphereHandle]
    selection: viser.GuiMarkdownHandle
    view_offset: np.ndarray  # (3,) metres from a looked-at point to the eye, for focusing on a finding
    camera_to_world: np.ndarray  # (F, 4, 4) per frame
    descriptions: dict[int, str] = field(default_factory=dict)
    facts: dict[int, Marker] = field(default_factory=dict)
    shown: MarkerFilter = field(default_factory=lambda: MarkerFilter(set(STATUS_COLOURS), set()))
    viewers: SceneViewers = field(default_factory=SceneViewers)
    rivets: viser.PointCloudHandle | None = None
    scale: float = 1.0  # metres, what markers and lines are sized by (_scene_scale)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def port(self) -> int:
        return self.server.get_port()

    def select(self, finding_id: int) -> None:
        """Show one finding's facts in the scene's side panel."""
        self.selection.content = self.descriptions[finding_id]

    def pick(self, finding_id: int, *, client_id: int) -> None:
        """A marker was clicked in viser client `client_id`: tell that client's user's page (viewers.picked)."""
        user_id = self.viewers.user_of(client_id)
        if user_id is not None:
            self.viewers.pick(user_id, finding_id)

    def _cameras_of(self, user_id: int) -> list[viser.ClientHandle]:
        clients = self.server.get_clients()
        return [clients[c] for c in self.viewers.clients_of(user_id) if c in clients]

    def restyle(self, finding_id: int, *, status: str) -> None:
        """A finding's status changed: recolour its marker and apply the filters to it."""
        if finding_id not in self.markers:
            return
        marker = replace(self.facts[finding_id], status=status)
        self.facts[finding_id] = marker
        self.descriptions[finding_id] = marker.describe()
        self.markers[finding_id].color = STATUS_COLOURS.get(status, UNKNOWN_STATUS_COLOUR)
        self.markers[finding_id].visible = self.shown.shows(marker)

    def apply_filter(self) -> None:
        for finding_id, handle in self.markers.items():
            handle.visible = self.shown.shows(self.facts[finding_id])

    def view_frame(self, position: int, *, user_id: int) -> None:
        """Put `user_id`'s viewers' cameras where the recording camera was at frame `position` (0-based, in order),
        looking along its optical axis."""
        if not 0 <= position < len(self.camera_to_world):
            raise NotFound(f"flight {self.flight_id} has no frame {position} (it has {len(self.camera_to_world)})")
        pose = self.camera_to_world[position]
        eye, forward = pose[:3, 3], pose[:3, 2]
        reach = float(np.linalg.norm(self.view_offset)) or 1.0
        for client in self._cameras_of(user_id):
            with client.atomic():
                client.camera.position = eye
                client.camera.look_at = eye + forward * reach

    def focus(self, finding_id: int, *, user_id: int) -> None:
        """Select a finding and turn `user_id`'s viewers' cameras to look at it from close by."""
        if finding_id not in self.markers:
            raise NotFound(f"finding {finding_id} is not in the 3D scene of flight {self.flight_id}")
        self.select(finding_id)
        target = np.asarray(self.markers[finding_id].position, dtype=np.float64)
        for client in self._cameras_of(user_id):
            # Setting the position drags look_at along with it, so look_at comes second.
            with client.atomic():
                client.camera.position = target + self.view_offset
                client.camera.look_at = target


def build_scene(server: viser.ViserServer, *, flight_id: int, content: SceneContent) -> FlightScene:
    """Add a flight's content to an empty viser server and keep the handles."""
    scale = _scene_scale(content)
    cloud = server.scene.add_point_cloud(
        "/structure",
        points=content.points.astype(np.float32),
        colors=content.colours,
        point_size=scale / 400.0,
        point_shape="rounded",
        precision="float32",
    )
    positions = content.camera_to_world[:, :3, 3]
    trajectory = _add_trajectory(server, positions, scale=scale)
    step = max(1, math.ceil(len(positions) / FRUSTUM_COUNT))
    frustums = [
        server.scene.add_camera_frustum(
            f"/cameras/frame_{index:06d}",
            fov=content.fov_y,
            aspect=content.aspect,
            scale=scale / 25.0,
            thickness=scale / 1500.0,
            color=FRUSTUM_COLOUR,
            wxyz=vtf.SO3.from_matrix(pose[:3, :3]).wxyz,
            position=pose[:3, 3],
        )
        for index, pose in list(enumerate(content.camera_to_world))[::step]
    ]
    selection = server.gui.add_markdown("Click a finding marker to see its details.")
    eye_direction = _aim_initial_camera(server, content)
    scene = FlightScene(
        flight_id,
        server,
        cloud,
        trajectory,
        frustums,
        {},
        selection,
        view_offset=eye_direction * scale / 6.0,
        camera_to_world=content.camera_to_world,
        scale=scale,
    )
    scene.shown.kinds = {m.kind for m in content.markers}
    if content.structure_model is not None:
        vertices, faces = content.structure_model
        server.scene.add_mesh_simple(
            "/structure_model",
            vertices=vertices,
            faces=faces,
            color=STRUCTURE_MODEL_COLOUR,
            opacity=0.6,
            flat_shading=True,
            side="double",
        )
    if len(content.rivets):
        scene.rivets = server.scene.add_point_cloud(
            "/rivets",
            points=content.rivets.astype(np.float32),
            colors=RIVET_COLOUR,
            point_size=scale / 150.0,
            point_shape="circle",
            precision="float32",
        )
    for marker in content.markers:
        scene.markers[marker.finding_id] = _add_marker(server, marker, scale=scale, on_select=scene.pick)
        scene.descriptions[marker.finding_id] = marker.describe()
        scene.facts[marker.finding_id] = marker
    _add_filter_controls(server, scene)
    return scene


def _add_trajectory(
    server: viser.ViserServer, positions: np.ndarray, *, scale: float
) -> viser.LineSegmentsHandle | None:
    """The camera path through (F, 3) positions, or None with fewer than two."""
    if len(positions) < 2:
        return None
    segments = np.stack([positions[:-1], positions[1:]], axis=1)
    return server.scene.add_line_segments(
        "/trajectory", points=segments, colors=TRAJECTORY_COLOUR, thickness=scale / 500.0
    )


def refresh_scene(scene: FlightScene, content: SceneContent) -> None:
    """Show `content` in an open scene whose flight has changed (a live flight's findings change frame by frame):
    new markers are added, changed ones redrawn, gone ones removed; the camera path and, once the session has
    ended, the structure's points follow. A class of finding not seen before is shown."""
    with scene._lock:
        current = {m.finding_id: m for m in content.markers}
        for finding_id in [f for f in scene.markers if current.get(f) != scene.facts[f]]:
            scene.markers.pop(finding_id).remove()
            del scene.facts[finding_id], scene.descriptions[finding_id]
        for marker in content.markers:
            if marker.finding_id in scene.markers:
                continue
            if marker.kind not in {m.kind for m in scene.facts.values()}:
                scene.shown.kinds.add(marker.kind)
            handle = _add_marker(scene.server, marker, scale=scene.scale, on_select=scene.pick)
            handle.visible = scene.shown.shows(marker)
            scene.markers[marker.finding_id] = handle
            scene.descriptions[marker.finding_id] = marker.describe()
            scene.facts[marker.finding_id] = marker
        if len(content.camera_to_world) != len(scene.camera_to_world):
            scene.camera_to_world = content.camera_to_world
            scene.trajectory = _add_trajectory(scene.server, content.camera_to_world[:, :3, 3], scale=scene.scale)
        if len(content.points) != len(scene.point_cloud.points):
            scene.point_cloud.points = content.points.astype(np.float32)
            scene.point_cloud.colors = content.colours


def _add_filter_controls(server: viser.ViserServer, scene: FlightScene) -> None:
    """A confidence threshold and one checkbox per status and per class, in the scene's side panel."""
    threshold = server.gui.add_slider("Min. confidence", min=0.0, max=1.0, step=0.05, initial_value=0.0)

    @threshold.on_update
    def _(_event) -> None:
        scene.shown.min_confidence = float(threshold.value)
        scene.apply_filter()

    def toggle(label: str, values: set[str], value: str) -> None:
        box = server.gui.add_checkbox(label, initial_value=True)

        @box.on_update
        def _(_event) -> None:
            (values.add if box.value else values.discard)(value)
            scene.apply_filter()

    with server.gui.add_folder("Status"):
        for status in STATUS_COLOURS:
            toggle(status, scene.shown.statuses, status)
    with server.gui.add_folder("Class"):
        for kind in sorted(scene.shown.kinds):
            toggle(kind, scene.shown.kinds, kind)


def _add_marker(server: viser.ViserServer, marker: Marker, *, scale: float, on_select) -> viser.IcosphereHandle:
    # Longer cracks get slightly bigger markers so they stand out, capped so none hides the structure.
    growth = 1.0 + min(marker.length_mm or 0.0, 200.0) / 200.0
    handle = server.scene.add_icosphere(
        f"/findings/F{marker.finding_id}",
        radius=scale / 180.0 * growth,
        color=STATUS_COLOURS.get(marker.status, UNKNOWN_STATUS_COLOUR),
        position=marker.position,
    )
    server.scene.add_label(
        f"/findings/F{marker.finding_id}/label",
        f"F{marker.finding_id}",
        position=(0.0, 0.0, 0.0),
        anchor="bottom-left",
        font_screen_scale=0.8,
    )
    if marker.polyline is not None and len(marker.polyline) >= 2:
        # A child of the marker, so it is placed relative to it and hidden with it.
        line = np.asarray(marker.polyline, dtype=np.float32) - np.asarray(marker.position, dtype=np.float32)
        server.scene.add_line_segments(
            f"/findings/F{marker.finding_id}/crack",
            points=np.stack([line[:-1], line[1:]], axis=1),
            colors=STATUS_COLOURS.get(marker.status, UNKNOWN_STATUS_COLOUR),
            thickness=3.0,
            thickness_units="screen",
        )

    @handle.on_click
    def _(event: viser.SceneNodePointerEvent) -> None:
        on_select(marker.finding_id, client_id=event.client.client_id)
        event.client.add_notification(
            title=f"Finding F{marker.finding_id}",
            body=f"{marker.kind}, {marker.confidence:.0%}: selected in the page",
            auto_close_seconds=6.0,
            with_close_button=True,
        )

    return handle


def _scene_scale(content: SceneContent) -> float:
    """The diagonal (metres) of what the scene shows, to size points, lines and markers."""
    everything = np.concatenate([content.points.reshape(-1, 3), content.camera_to_world[:, :3, 3]])
    if len(everything) == 0:
        return 1.0
    diagonal = float(np.linalg.norm(everything.max(axis=0) - everything.min(axis=0)))
    return diagonal if diagonal > 0 else 1.0


def _xyz(vector: np.ndarray) -> tuple[float, float, float]:
    """A (3,) array as the plain (x, y, z) floats viser's camera and up-direction setters take."""
    x, y, z = (float(v) for v in vector)
    return x, y, z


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
        server.scene.set_up_direction(_xyz(up))
    server.initial_camera.look_at = _xyz(target)
    server.initial_camera.position = _xyz(target + 1.3 * (mean_camera - target))
    towards_eye = mean_camera - target
    length = np.linalg.norm(towards_eye)
    return towards_eye / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
