"""The report's header, entered per flight: what a maintenance organisation's inspection record names beside the
findings (the aircraft, the zone and task card with its AMM/SRM references, how it was inspected and by whom, and
the NRC or work-order references the findings are raised against)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from iiw.server.structures.frame import PRINTABLE

Method = Literal["general_visual", "detailed_visual"]
METHODS: dict[str, str] = {
    "general_visual": "General visual inspection (GVI)",
    "detailed_visual": "Detailed visual inspection (DET)",
}


def _text(max_length: int, description: str):
    return Field(None, max_length=max_length, pattern=PRINTABLE, description=description)


class ReportMetadata(BaseModel):
    """Every field may be left empty; the completeness check names the empty ones."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)

    aircraft_type: str | None = _text(120, "Aircraft (or structure) type and model: A320-214.")
    aircraft_serial: str | None = _text(60, "Manufacturer's serial number (MSN).")
    registration: str | None = _text(30, "Registration: D-AIZA.")
    zone: str | None = _text(200, "Zone or area inspected: 191, fuselage lower shell STA 540-620.")
    task_card: str | None = _text(120, "Task card.")
    references: str | None = _text(500, "AMM / SRM references.")
    method: Method | None = Field(None, description="General or detailed visual inspection.")
    equipment: str | None = _text(300, "Equipment: the vehicle, camera and lens.")
    lighting: str | None = _text(200, "Lighting during the recording.")
    inspector: str | None = _text(120, "Inspector's name.")
    inspector_qualification: str | None = _text(200, "Inspector's qualification or authorisation.")
    work_orders: str | None = _text(500, "NRC or work-order references.")

    @field_validator("*", mode="before")
    @classmethod
    def _empty_is_none(cls, value: object) -> object:
        return None if isinstance(value, str) and not value.strip() else value


# The header's rows in the order the report prints them, with their labels.
HEADER_FIELDS: dict[str, str] = {
    "aircraft_type": "Aircraft type",
    "aircraft_serial": "Serial number (MSN)",
    "registration": "Registration",
    "zone": "Zone",
    "task_card": "Task card",
    "references": "AMM / SRM references",
    "method": "Method",
    "equipment": "Equipment",
    "lighting": "Lighting",
    "inspector": "Inspector",
    "inspector_qualification": "Inspector's qualification",
    "work_orders": "NRC / work orders",
}
AIRCRAFT_FIELDS = ("aircraft_type", "aircraft_serial", "registration")


def header_form() -> list[dict[str, Any]]:
    """The header's fields as the console's form draws them, from the model's own schema: name, label,
    description, the longest text allowed, and for a choice its values with their labels."""
    properties = ReportMetadata.model_json_schema()["properties"]
    fields = []
    for name, label in HEADER_FIELDS.items():
        options: list[dict[str, Any]] = properties[name].get("anyOf", [])
        text = next((option for option in options if option.get("type") == "string"), {})
        fields.append(
            {
                "name": name,
                "label": label,
                "description": properties[name].get("description", ""),
                "max_length": text.get("maxLength"),
                "choices": METHODS if name == "method" else None,
            }
        )
    return fields


def metadata_of(stored: dict | None) -> ReportMetadata:
    """A flight's stored header (Flight.report_metadata); all empty when none was entered."""
    return ReportMetadata.model_validate(stored or {})


def missing_fields(metadata: ReportMetadata, *, structure_kind: str) -> list[str]:
    """The header fields still empty, by label; the aircraft's own only on an aircraft."""
    return [
        label
        for name, label in HEADER_FIELDS.items()
        if getattr(metadata, name) is None and (structure_kind == "aircraft" or name not in AIRCRAFT_FIELDS)
    ]
