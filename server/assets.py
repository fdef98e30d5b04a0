"""Where the shipped browser front end and migrations are: the data packages iiw.web and iiw.migrations."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Literal

PACKAGES = {"web": "iiw.web", "migrations": "iiw.migrations"}


def asset_dir(name: Literal["web", "migrations"]) -> Path:
    """The folder of `name`: web/ or alembic/ in a checkout (editable install), inside the wheel otherwise."""
    # Both are folders without __init__.py (alembic/ must never shadow the Alembic library), so they import as
    # namespace packages; importlib.resources cannot read those through setuptools' editable finder, the spec can.
    spec = importlib.util.find_spec(PACKAGES[name])
    locations = [Path(p) for p in (spec.submodule_search_locations or [])] if spec else []
    for location in locations:
        if location.is_dir():
            return location
    raise FileNotFoundError(f"the installed iiw package has no {PACKAGES[name]} folder; reinstall it")
