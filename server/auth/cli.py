"""`iiw user add|list|role` and the demo account of `iiw demo`."""

from __future__ import annotations

import argparse
import getpass
import secrets
import sys
from collections.abc import Callable

from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.auth.service import Role, add_user, end_sessions, list_users, set_disabled, set_role
from iiw.server.cli_support import open_database
from iiw.server.errors import BadInput

DEMO_USER = "demo"
DEMO_ROLE = "lead"


def add_commands(command: Callable[..., argparse.ArgumentParser]) -> None:
    user = command("user", None, "Accounts: add one, list them, change a role.")
    users = user.add_subparsers(title="user commands", metavar="USER_COMMAND")
    roles = [r.name for r in Role]
    add = command(
        "add", add_account, "Add an account (prompts for the password unless --password is given).", group=users
    )
    add.add_argument("name", help="user name")
    add.add_argument("--role", choices=roles, required=True, help="viewer < inspector < lead < admin")
    add.add_argument("--password", help="the password (visible to other users of this machine: prefer the prompt)")
    command("list", list_accounts, "List the accounts and their roles.", group=users)
    role = command("role", change_role, "Change an account's role.", group=users)
    role.add_argument("name", help="user name")
    role.add_argument("role", choices=roles, help="the new role")
    disable = command("disable", disable_account, "Disable an account and end its sessions.", group=users)
    disable.add_argument("name", help="user name")
    enable = command("enable", enable_account, "Let a disabled account sign in again.", group=users)
    enable.add_argument("name", help="user name")
    sign_out = command("sign-out", sign_out_account, "End every session of an account.", group=users)
    sign_out.add_argument("name", help="user name")


def add_account(args: argparse.Namespace) -> int:
    from iiw.server.db import transaction

    password = args.password
    if password is None:
        if not sys.stdin.isatty():
            password = sys.stdin.readline().rstrip("\n")
        else:
            password = getpass.getpass(f"password for {args.name}: ")
            if getpass.getpass("again: ") != password:
                raise BadInput("the two passwords differ; nothing was saved")
    with transaction(open_database()) as session:
        user = add_user(session, name=args.name, role=args.role, password=password)
        print(f"added {user.name} ({user.role})")
    return 0


def list_accounts(_args: argparse.Namespace) -> int:
    with open_database()() as session:
        for user in list_users(session):
            print(f"{user.name}\t{user.role}")
    return 0


def change_role(args: argparse.Namespace) -> int:
    from iiw.server.db import transaction

    with transaction(open_database()) as session:
        user = set_role(session, name=args.name, role=args.role)
        print(f"{user.name} is now a {user.role}")
    return 0


def disable_account(args: argparse.Namespace) -> int:
    return _change_account(
        lambda s: f"{set_disabled(s, name=args.name, disabled=True).name} is disabled; its sessions have ended"
    )


def enable_account(args: argparse.Namespace) -> int:
    return _change_account(lambda s: f"{set_disabled(s, name=args.name, disabled=False).name} may sign in again")


def sign_out_account(args: argparse.Namespace) -> int:
    return _change_account(lambda s: f"ended {end_sessions(s, name=args.name)} session(s) of {args.name}")


def _change_account(change: Callable[[Session], str]) -> int:
    """Run `change` in one transaction and print what it says it did."""
    from iiw.server.db import transaction

    with transaction(open_database()) as session:
        print(change(session))
    return 0


def ensure_demo_account(factory) -> tuple[str, str]:
    """Give the demo account (a lead) a fresh random password, creating it if needed; returns (name, password)."""
    from argon2 import PasswordHasher

    from iiw.server.db import transaction
    from iiw.server.models import User

    password = secrets.token_urlsafe(9)
    with transaction(factory) as session:
        user = session.scalar(select(User).where(User.name == DEMO_USER))
        if user is None:
            add_user(session, name=DEMO_USER, role=DEMO_ROLE, password=password)
        else:
            user.password_hash = PasswordHasher().hash(password)
    return DEMO_USER, password
