"""Loading a structure model (OBJ, STL, PLY, glTF/GLB through trimesh) and registering it to a flight's world.

The model is shown in the 3D scene instead of (or beside) the structure fused from depth. Its vertices are
scaled from the file's units to metres and moved by model_to_world, the rigid transform that places the model
in the world frame of the flight's poses (for a hangar survey: the aircraft's datum to the tracker's origin).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.geometry.poses import transform_points

SUFFIXES = (".obj", ".stl", ".ply", ".gltf", ".glb")


@dataclass(frozen=True)
class StructureModel:
    """vertices: (N, 3) float32 world metres. faces: (M, 3) int32 vertex indices. source: the file it came from."""

    vertices: np.ndarray
    faces: np.ndarray
    source: str


def load_structure_model(
    path: str | Path, *, model_to_world: np.ndarray | None = None, metres_per_unit: float = 1.0
) -> StructureModel:
    """Read a triangle mesh (every mesh of a scene file, in its scene placement) and put it in the world.

    model_to_world: (4, 4) rigid transform applied after scaling (identity when None). metres_per_unit: 0.001
    for a model drawn in millimetres. RecordingError names the file when it is missing, unreadable or empty.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise RecordingError(path, "does not exist (a structure model is an OBJ, STL, PLY or glTF file)")
    if path.suffix.lower() not in SUFFIXES:
        raise RecordingError(path, f"is not a structure model; expected one of {', '.join(SUFFIXES)}")
    if not metres_per_unit > 0:
        raise RecordingError(path, f"metres_per_unit must be positive, not {metres_per_unit!r}")
    transform = np.eye(4) if model_to_world is None else np.asarray(model_to_world, dtype=np.float64)
    rotation = transform[:3, :3]
    if transform.shape != (4, 4) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6):
        raise RecordingError(path, "model_to_world must be a 4x4 rigid transform")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as error:  # trimesh raises many kinds on a malformed file; all mean the same to a user
        raise RecordingError(path, f"cannot be read as a mesh ({type(error).__name__}: {error})") from None
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3))), dtype=np.int64)
    if len(vertices) == 0 or len(faces) == 0:
        raise RecordingError(path, "holds no triangles")
    world = transform_points(transform, vertices * metres_per_unit)
    return StructureModel(vertices=world.astype(np.float32), faces=faces.astype(np.int32), source=str(path))
