"""What the API says about accounts and sessions. Passwords come in as secrets and never go out."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, SecretStr

RoleName = Literal["viewer", "inspector", "lead", "admin"]


class LoginIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=80)
    password: SecretStr = Field(min_length=1, max_length=1000)


class MeOut(BaseModel):
    name: str
    role: RoleName
    csrf_token: str = Field(description="Send it back in the X-CSRF-Token header on POST, PUT, PATCH and DELETE.")


class UserIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=80)
    role: RoleName
    password: SecretStr = Field(min_length=8, max_length=1000)


class UserOut(BaseModel):
    name: str
    role: RoleName
    created_at: datetime
