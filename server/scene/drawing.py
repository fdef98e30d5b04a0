"""Drawing a flight's scene on a viser server, and redrawing it as reviews and live flights change it.

What everyone sees alike is drawn once on the server's scene: the structure's points, the camera path, frustums and
the rivets (clickable). What is a user's own is drawn per viser client: the finding markers that user's filter
shows and the side panel's description of that user's selection. So one inspector's filter or selection never
changes another's view (each user's cameras are moved only for that user, see FlightScene.focus)."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field, replace

import numpy as np
import trimesh
import viser
import viser.transforms as vtf

from iiw.server.errors import NotFound
from iiw.server.reviews.service import UNREVIEWED
from iiw.server.scene.reads import Marker, SceneContent
from iiw.server.scene.viewers import SceneViewers

FRUSTUM_COUNT = 12
# The most segments the camera path is drawn with: at 30 frames/s a pose is millimetres from the last, and a
# software renderer pays for every segment every frame (10,000 cost it as much as all the markers).
TRAJECTORY_SEGMENTS = 1000
LABELLED_MARKERS = 50  # markers a view labels with their finding's id, the most confident first
STATUS_COLOURS = {  # RGB, shared with web/style.css's --status-* colours (server/reviews/service.py: STATUSES)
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
NO_SELECTION = "Click a finding marker or a rivet to open it in the console."
# One unit sphere, instanced for every marker and every rivet (viser's batched meshes report which was clicked).
# 80 faces: a marker is a few pixels across, and a software renderer's frame time grows with the triangles it sets
# up (on benchmarks/large_flight.py's flight, 1,000 markers of 320 faces took it half a second a frame, of 80 faces
# a quarter).
_SPHERE = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
SPHERE_VERTICES = np.asarray(_SPHERE.vertices, dtype=np.float32)
SPHERE_FACES = np.asarray(_SPHERE.faces, dtype=np.int32)


@dataclass(frozen=True)
class MarkerFilter:
    """Which markers a user's view shows: None for a criterion means any value passes it. Unreviewed weak-evidence
    markers only with include_weak, as the queue lists them (findings.service.list_findings)."""

    statuses: frozenset[str] | None = None
    kinds: frozenset[str] | None = None
    min_confidence: float = 0.0
    min_length_mm: float | None = None
    max_length_mm: float | None = None
    include_weak: bool = False

    def shows(self, marker: Marker) -> bool:
        if marker.weak and marker.status == UNREVIEWED and not self.include_weak:
            return False
        if self.statuses is not None and marker.status not in self.statuses:
            return False
        if self.kinds is not None and marker.kind not in self.kinds:
            return False
        if marker.confidence < self.min_confidence:
            return False
        if self.min_length_mm is None and self.max_length_mm is None:
            return True
        if marker.length_mm is None:
            return False
        low = self.min_length_mm if self.min_length_mm is not None else -math.inf
        high = self.max_length_mm if self.max_length_mm is not None else math.inf
        return low <= marker.length_mm <= high


@dataclass
class ClientView:
    """One viser client's own part of the scene: its markers (those its user's filter shows, one instance each of
    a batched sphere) with their labels and crack lines, and its side panel's selection text."""

    client: viser.ClientHandle
    user_id: int
    selection: viser.GuiMarkdownHandle
    markers: viser.BatchedMeshHandle | None = None
    shown_ids: list[int] = field(default_factory=list)  # the finding of each instance of `markers`, in order
    decorations: list[viser.SceneNodeHandle] = field(default_factory=list)  # labels and crack lines

    def colour_of(self, finding_id: int) -> tuple[int, int, int] | None:
        """The colour this view draws `finding_id`'s marker in; None when its filter hides it."""
        if self.markers is None or finding_id not in self.shown_ids:
            return None
        colours = np.asarray(self.markers.batched_colors).reshape(-1, 3)
        r, g, b = (int(c) for c in colours[self.shown_ids.index(finding_id)])
        return r, g, b


@dataclass
class FlightScene:
    """A running viser server with the handles of what it shows. `viewers` knows whose each connected client is
    and what each user last clicked in the 3D view, for that user's page to follow; `views` holds each client's
    own markers and selection, `filters` and `selected` each user's filter and selected finding."""

    flight_id: int
    server: viser.ViserServer
    point_cloud: viser.PointCloudHandle
    trajectory: viser.LineSegmentsHandle | None
    frustums: list[viser.CameraFrustumHandle]
    view_offset: np.ndarray  # (3,) metres from a looked-at point to the eye, for focusing on a finding
    camera_to_world: np.ndarray  # (F, 4, 4) per frame
    facts: dict[int, Marker] = field(default_factory=dict)
    viewers: SceneViewers = field(default_factory=SceneViewers)
    rivets: viser.BatchedMeshHandle | None = None
    rivet_ids: tuple[int, ...] = ()  # the rivet of each instance of `rivets`
    scale: float = 1.0  # metres, what markers and lines are sized by (_scene_scale)
    views: dict[int, ClientView] = field(default_factory=dict)  # by viser client id
    filters: dict[int, MarkerFilter] = field(default_factory=dict)  # by user id; absent: MarkerFilter()
    selected: dict[int, str] = field(default_factory=dict)  # by user id: the side panel's text
    _lock: threading.RLock = field(default_factory=threading.RLock)

    @property
    def port(self) -> int:
        return self.server.get_port()

    def views_of(self, user_id: int) -> list[ClientView]:
        with self._lock:
            return [view for view in self.views.values() if view.user_id == user_id]

    def open_view(self, client: viser.ClientHandle) -> None:
        """Draw a newly connected client's own part of the scene, as its user's filter and selection have it."""
        user_id = self.viewers.user_of(client.client_id)
        if user_id is None:
            return  # refused, or gone already
        with self._lock:
            text = self.selected.get(user_id, NO_SELECTION)
            view = ClientView(client, user_id, client.gui.add_markdown(text))
            self.views[client.client_id] = view
            self._draw_markers(view)

    def close_view(self, client_id: int) -> None:
        with self._lock:
            self.views.pop(client_id, None)

    def describe(self, text: str, *, user_id: int) -> None:
        """Show `text` in the side panel of every viewer of `user_id`."""
        with self._lock:
            self.selected[user_id] = text
            for view in self.views_of(user_id):
                view.selection.content = text

    def pick(self, finding_id: int, *, client_id: int) -> None:
        """A marker was clicked in viser client `client_id`: tell that client's user's page (viewers.picked)."""
        user_id = self.viewers.user_of(client_id)
        if user_id is not None:
            self.viewers.pick(user_id, finding_id=finding_id)

    def pick_rivet(self, rivet_id: int, *, client_id: int) -> None:
        """A rivet was clicked in viser client `client_id`: its user's page opens its second opinion."""
        user_id = self.viewers.user_of(client_id)
        if user_id is not None:
            self.describe(f"**Rivet R{rivet_id}**\n\nIts second opinion is open in the console.", user_id=user_id)
            self.viewers.pick(user_id, rivet_id=rivet_id)

    def set_filter(self, shown: MarkerFilter, *, user_id: int) -> None:
        """Show `user_id` only the markers `shown` lets through, in every viewer of theirs and no one else's."""
        with self._lock:
            self.filters[user_id] = shown
            for view in self.views_of(user_id):
                self._draw_markers(view)

    def restyle(self, finding_id: int, *, status: str) -> None:
        """A finding's status changed: recolour its marker in every view (and apply each view's filter to it)."""
        with self._lock:
            if finding_id not in self.facts:
                return
            self.facts[finding_id] = replace(self.facts[finding_id], status=status)
            for view in list(self.views.values()):
                self._draw_markers(view)

    def update_markers(self, markers: list[Marker]) -> None:
        """Replace what the markers show (a live flight's findings change frame by frame) and redraw every view."""
        with self._lock:
            self.facts = {m.finding_id: m for m in markers}
            for view in list(self.views.values()):
                self._draw_markers(view)

    def view_frame(self, position: int, *, user_id: int) -> None:
        """Put `user_id`'s viewers' cameras where the recording camera was at frame `position` (0-based, in order),
        looking along its optical axis."""
        if not 0 <= position < len(self.camera_to_world):
            raise NotFound(f"flight {self.flight_id} has no frame {position} (it has {len(self.camera_to_world)})")
        pose = self.camera_to_world[position]
        eye, forward = pose[:3, 3], pose[:3, 2]
        reach = float(np.linalg.norm(self.view_offset)) or 1.0
        for view in self.views_of(user_id):
            with view.client.atomic():
                view.client.camera.position = eye
                view.client.camera.look_at = eye + forward * reach

    def focus(self, finding_id: int, *, user_id: int) -> None:
        """Select a finding for `user_id` and turn that user's viewers' cameras to look at it from close by."""
        marker = self.facts.get(finding_id)
        if marker is None:
            raise NotFound(f"finding {finding_id} is not in the 3D scene of flight {self.flight_id}")
        self.describe(marker.describe(), user_id=user_id)
        target = np.asarray(marker.position, dtype=np.float64)
        for view in self.views_of(user_id):
            # Setting the position drags look_at along with it, so look_at comes second.
            with view.client.atomic():
                view.client.camera.position = target + self.view_offset
                view.client.camera.look_at = target

    def _draw_markers(self, view: ClientView) -> None:
        """(Re)draw `view`'s markers: those its user's filter shows, coloured by status. Holds the lock."""
        for node in [view.markers, *view.decorations]:
            if node is not None:
                node.remove()
        view.markers, view.decorations = None, []
        shown = self.filters.get(view.user_id, MarkerFilter())
        markers = [m for m in self.facts.values() if shown.shows(m)]
        view.shown_ids = [m.finding_id for m in markers]
        if not markers:
            return
        colours = np.array([STATUS_COLOURS.get(m.status, UNKNOWN_STATUS_COLOUR) for m in markers], dtype=np.uint8)
        # Longer cracks get slightly bigger markers so they stand out, capped so none hides the structure.
        radii = np.array([self.scale / 180.0 * (1.0 + min(m.length_mm or 0.0, 200.0) / 200.0) for m in markers])
        scene = view.client.scene
        view.markers = _add_spheres(
            scene, "/findings", positions=np.array([m.position for m in markers]), radii=radii, colours=colours
        )
        ids = list(view.shown_ids)

        @view.markers.on_click
        def _(event: viser.SceneNodePointerEvent) -> None:
            if event.instance_index is None or not 0 <= event.instance_index < len(ids):
                return
            picked = self.facts.get(ids[event.instance_index])
            if picked is None:
                return
            self.pick(picked.finding_id, client_id=event.client.client_id)
            event.client.add_notification(
                title=f"Finding F{picked.finding_id}",
                body=f"{picked.kind}, {picked.confidence:.0%}: selected in the page",
                auto_close_seconds=6.0,
                with_close_button=True,
            )

        # Every crack line in one node, and labels on the most confident markers only: a node per marker costs a
        # software-rendered browser seconds a frame at a thousand markers (benchmarks/large_flight.py), and a
        # thousand labels could not be read anyway.
        cracks = [
            (np.asarray(m.polyline, dtype=np.float32), colour)
            for m, colour in zip(markers, colours, strict=True)
            if m.polyline is not None and len(m.polyline) >= 2
        ]
        if cracks:
            view.decorations.append(
                scene.add_line_segments(
                    "/finding-cracks",
                    points=np.concatenate([np.stack([line[:-1], line[1:]], axis=1) for line, _ in cracks]),
                    colors=np.concatenate([np.tile(colour, (len(line) - 1, 2, 1)) for line, colour in cracks]),
                    thickness=3.0,
                    thickness_units="screen",
                )
            )
        for marker in sorted(markers, key=lambda m: (-m.confidence, m.finding_id))[:LABELLED_MARKERS]:
            view.decorations.append(
                scene.add_label(
                    f"/finding-labels/F{marker.finding_id}",
                    f"F{marker.finding_id}",
                    position=marker.position,
                    anchor="bottom-left",
                    font_screen_scale=0.8,
                )
            )


def build_scene(
    server: viser.ViserServer, *, flight_id: int, content: SceneContent, viewers: SceneViewers
) -> FlightScene:
    """Add a flight's shared content to an empty viser server, keep the handles, and draw each client `viewers`
    admits its own part when it connects. The side panel starts minimised: the console's legend and queue say
    what it would."""
    scale = _scene_scale(content)
    _light_cheaply(server, lit_model=content.structure_model is not None)
    cloud = server.scene.add_point_cloud(
        "/structure",
        points=content.points.astype(np.float32),
        colors=content.colours,
        # A thinned cloud's points just overlap: larger ones would only cost a software renderer fill.
        point_size=scale / 400.0
        if content.point_spacing_m is None
        else min(scale / 400.0, 1.5 * content.point_spacing_m),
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
    eye_direction = _aim_initial_camera(server, content)
    scene = FlightScene(
        flight_id,
        server,
        cloud,
        trajectory,
        frustums,
        view_offset=eye_direction * scale / 6.0,
        camera_to_world=content.camera_to_world,
        facts={m.finding_id: m for m in content.markers},
        viewers=viewers,
        scale=scale,
    )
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
        scene.rivets, scene.rivet_ids = _add_rivets(server, scene, content), content.rivet_ids
    server.gui.main_panel.minimize()
    server.on_client_connect(scene.open_view)
    server.on_client_disconnect(lambda client: scene.close_view(client.client_id))
    return scene


def _light_cheaply(server: viser.ViserServer, *, lit_model: bool) -> None:
    """viser's default lights without their shadows, and its environment map only for a structure model.

    Nothing here casts a shadow worth seeing (markers and rivets cast none; the points are unlit), yet the default
    light's three shadow cascades are drawn every frame; and the environment map lights only physically shaded
    surfaces, of which the structure model is the one, while its prefiltering costs a software renderer seconds
    before the first frame."""
    server.scene.configure_default_lights(cast_shadow=False)
    if not lit_model:
        server.scene.configure_environment_map(hdri=None)


def _add_rivets(server: viser.ViserServer, scene: FlightScene, content: SceneContent) -> viser.BatchedMeshHandle:
    """The rivets, one clickable sphere each: a click opens that rivet's second opinion in its user's page."""
    radii = np.full(len(content.rivets), scene.scale / 300.0)
    handle = _add_spheres(server.scene, "/rivets", positions=content.rivets, radii=radii, colours=RIVET_COLOUR)
    ids = content.rivet_ids

    @handle.on_click
    def _(event: viser.SceneNodePointerEvent) -> None:
        if event.instance_index is not None and 0 <= event.instance_index < len(ids):
            scene.pick_rivet(ids[event.instance_index], client_id=event.client.client_id)

    return handle


def _add_spheres(
    scene: viser.SceneApi,
    name: str,
    *,
    positions: np.ndarray,
    radii: np.ndarray,
    colours: np.ndarray | tuple[int, int, int],
) -> viser.BatchedMeshHandle:
    """One batched node of spheres at (N, 3) `positions` (metres) with (N,) `radii`, coloured (N, 3) or all
    alike; a click on one reports its index. Toon-shaded and without shadows: the standard material's shaders
    stall a software-rendered viewer (a browser without a GPU) for half a minute as they compile."""
    return scene.add_batched_meshes_simple(
        name,
        vertices=SPHERE_VERTICES,
        faces=SPHERE_FACES,
        batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(positions), 1)),
        batched_positions=np.asarray(positions, dtype=np.float32),
        batched_scales=np.asarray(radii, dtype=np.float32),
        batched_colors=colours,
        lod="off",
        material="toon3",
        cast_shadow=False,
        receive_shadow=False,
    )


def _add_trajectory(
    server: viser.ViserServer, positions: np.ndarray, *, scale: float
) -> viser.LineSegmentsHandle | None:
    """The camera path through (F, 3) positions, or None with fewer than two: through every pose, or evenly spaced
    ones (the first and the last among them) when that would take more than TRAJECTORY_SEGMENTS segments."""
    if len(positions) < 2:
        return None
    step = math.ceil((len(positions) - 1) / TRAJECTORY_SEGMENTS)
    kept = positions[np.unique(np.r_[np.arange(0, len(positions), step), len(positions) - 1])]
    segments = np.stack([kept[:-1], kept[1:]], axis=1)
    return server.scene.add_line_segments(
        "/trajectory", points=segments, colors=TRAJECTORY_COLOUR, thickness=scale / 500.0
    )


def refresh_scene(scene: FlightScene, content: SceneContent) -> None:
    """Show `content` in an open scene whose flight has changed (a live flight's findings change frame by frame):
    every view's markers are redrawn; the camera path and, once the session has ended, the structure's points
    follow."""
    with scene._lock:
        if {m.finding_id: m for m in content.markers} != scene.facts:
            scene.update_markers(content.markers)
        if len(content.camera_to_world) != len(scene.camera_to_world):
            scene.camera_to_world = content.camera_to_world
            scene.trajectory = _add_trajectory(scene.server, content.camera_to_world[:, :3, 3], scale=scene.scale)
        if len(content.points) != len(scene.point_cloud.points):
            scene.point_cloud.points = content.points.astype(np.float32)
            scene.point_cloud.colors = content.colours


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
