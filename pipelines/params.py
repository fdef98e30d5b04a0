"""Slider metadata on pydantic fields: one declaration gives validation, the browser's sliders and provenance."""

from __future__ import annotations

from typing import Any

from pydantic import Field


def slider(default: float, *, ge: float, le: float, step: float, unit: str = "", help: str) -> Any:
    """A numeric parameter shown as a slider: range [ge, le], step, unit and help text in its JSON schema."""
    return Field(
        default,
        ge=ge,
        le=le,
        description=help,
        json_schema_extra={"step": step, "unit": unit, "widget": "slider"},
    )


def choice(default: str, *, help: str) -> Any:
    """A parameter picked from a list (its type is a Literal of the options), shown as a selector."""
    return Field(default, description=help, json_schema_extra={"widget": "select"})
