"""What a password must be: at least MIN_LENGTH characters, not a common password, not one character repeated."""

from __future__ import annotations

from functools import lru_cache
from importlib.resources import files

from iiw.server.errors import BadInput

MIN_LENGTH = 12
MIN_DISTINCT = 4  # "aaaaaaaaaaaa" and "abababababab" are long but guessed at once


@lru_cache(maxsize=1)
def common_passwords() -> frozenset[str]:
    """The shipped list (common_passwords.txt beside this module), lower-case."""
    text = files("iiw.server.auth").joinpath("common_passwords.txt").read_text(encoding="utf-8")
    return frozenset(line for line in text.splitlines() if line and not line.startswith("#"))


def check_password(password: str) -> None:
    """BadInput naming what is wrong with `password`; nothing when it will do."""
    if len(password) < MIN_LENGTH:
        raise BadInput(f"a password must have at least {MIN_LENGTH} characters")
    if len(set(password)) < MIN_DISTINCT:
        raise BadInput(f"a password must have at least {MIN_DISTINCT} different characters")
    if password.lower() in common_passwords():
        raise BadInput("that password is on the list of common passwords; choose another")
