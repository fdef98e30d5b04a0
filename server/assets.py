"""Where the shipped web/ and alembic/ folders are, in a checkout or an installed wheel."""
from __future__ import annotations

from importlib import resources
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parent.parent


def asset_dir(name: str) -> Path:
    """The folder `web` or `alembic`: beside the server package in a checkout, else the wheel's iiw_<name> data."""
    local = _CHECKOUT / name
    if local.is_dir():
        return local
    return Path(str(resources.files(f"iiw_{name}")))
