"""A finding's evidence frame by frame, for the console's "seen in k of n" strip: each frame that saw it or could
have, with the finding's crack line projected into that frame's image."""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.pipelines.evidence import project_points
from iiw.server.errors import NotFound
from iiw.server.findings.service import get_finding, weak_evidence
from iiw.server.flights.cameras import camera_model
from iiw.server.models import Finding, Frame


def evidence_frames(session: Session, *, finding_id: int) -> dict[str, Any]:
    """The finding's evidence counts and, per frame that detected it or could have and did not (by index), its
    crack line (its position, when it has no line) projected into that frame: [[u, v], ...] pixels of an image
    image_size_px ([width, height]) large."""
    finding = get_finding(session, finding_id=finding_id)
    if finding.evidence is None:
        raise NotFound(f"finding {finding_id} has no evidence: it was stored before evidence was kept, or fused live")
    indices = {"detected": finding.evidence["detected"], "missed": finding.evidence["missed"]}
    wanted = sorted({i for frames in indices.values() for i in frames})
    rows = session.scalars(select(Frame).where(Frame.flight_id == finding.flight_id, Frame.index.in_(wanted)))
    poses = {row.index: np.asarray(row.body_to_world, dtype=np.float64) for row in rows}
    camera = camera_model(finding.flight.camera)
    line = _line(finding)
    frames = []
    for index in wanted:
        projected = project_points(line, camera=camera, camera_to_world=poses[index] @ camera.camera_to_body)
        frames.append(
            {
                "index": index,
                "detected": index in indices["detected"],
                "polyline_px": [[round(float(u), 1), round(float(v), 1)] for u, v, _ in projected],
            }
        )
    return {
        "finding_id": finding.id,
        "confidence": finding.confidence,
        "weak_evidence": weak_evidence(finding),
        "image_size_px": [camera.width, camera.height],  # what polyline_px is measured in
        **{k: finding.evidence[k] for k in ("frames_in_view", "frames_detected", "occluded", "unresolved")},
        "frames": frames,
    }


def _line(finding: Finding) -> np.ndarray:
    if finding.polyline:
        return np.asarray(finding.polyline, dtype=np.float64)
    return np.array([[finding.x, finding.y, finding.z]])
