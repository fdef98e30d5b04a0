"""Where the shipped web/ and alembic/ folders are, in a checkout or an installed wheel."""
from __future__ import annotations

import importlib
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parent.parent


def asset_dir(name: str) -> Path:
    """The folder `web` or `alembic`: beside the server package in a checkout, else the wheel's iiw_<name> data."""
    local = _CHECKOUT / name
    if local.is_dir():
        return local
    # The data packages have no __init__.py, so they import as namespace packages with a one-entry __path__.
    return Path(next(iter(importlib.import_module(f"iiw_{name}").__path__)))
