"""A finding's evidence: the frames that could have seen it and those that did, and the calibrated probability,
computed from that evidence, that it is a real defect."""

from iiw.pipelines.evidence.assess import Assessment, assess_findings
from iiw.pipelines.evidence.calibration import CalibrationModel, load_calibration
from iiw.pipelines.evidence.features import FEATURE_NAMES, evidence_features
from iiw.pipelines.evidence.visibility import Evidence, FrameView, finding_evidence, frame_view, project_points

__all__ = [
    "FEATURE_NAMES",
    "Assessment",
    "CalibrationModel",
    "Evidence",
    "FrameView",
    "assess_findings",
    "evidence_features",
    "finding_evidence",
    "frame_view",
    "load_calibration",
    "project_points",
]
