"""Who watches a flight's 3D scene: only the console's proxy gets in, and each viewer's picks are its own.

A viser server listens on loopback, where any local program could connect. So the proxy asks for a one-use ticket
for the signed-in user before it connects, and sends it in the TICKET_HEADER of its handshake; the browser never
sees it. A connection without a valid ticket is closed before the server has sent it anything. Every viser client
is then known as one user's, so a marker click selects the finding for that user only, and the console turns only
that user's cameras.
"""

from __future__ import annotations

import secrets
import threading
from dataclasses import dataclass

import viser

TICKET_HEADER = "X-IIW-Scene-Ticket"
UNADMITTED = 1008  # WebSocket close code: policy violation


@dataclass(frozen=True)
class Pick:
    """What a user clicked last in a scene (a finding's marker or a rivet) and how many clicks so far."""

    count: int = 0
    finding_id: int | None = None
    rivet_id: int | None = None


class SceneViewers:
    """The tickets, viewers and picks of one scene; thread-safe (the viser server runs on its own thread)."""

    def __init__(self) -> None:
        self._tickets: dict[str, int] = {}
        self._user_of: dict[int, int] = {}
        self._picked: dict[int, Pick] = {}
        self._lock = threading.Lock()

    def issue(self, user_id: int) -> str:
        """A new one-use ticket that admits one connection on behalf of `user_id`."""
        ticket = secrets.token_urlsafe(32)
        with self._lock:
            self._tickets[ticket] = user_id
        return ticket

    def guard(self, server: viser.ViserServer) -> None:
        """Admit to `server` only connections that bring a ticket.

        viser has no public hook on its handshake, so this reads its websocket server's connection table: the
        connect callbacks run before the server sends a client anything, which is what makes the refusal safe."""
        websockets = server._websock_server

        @websockets.on_client_connect
        async def admit(client) -> None:
            connection = websockets._live_connections.get(client.client_id)
            request = getattr(connection, "request", None)
            ticket = request.headers.get(TICKET_HEADER) if request is not None else None
            with self._lock:
                user_id = self._tickets.pop(ticket, None) if ticket else None
                if user_id is not None:
                    self._user_of[client.client_id] = user_id
            if user_id is None and connection is not None:
                await connection.close(UNADMITTED, "connect through the IIW console")

        @websockets.on_client_disconnect
        def leave(client) -> None:
            with self._lock:
                self._user_of.pop(client.client_id, None)

    def user_of(self, client_id: int) -> int | None:
        """The user an admitted viser client watches for; None for a refused or gone one."""
        with self._lock:
            return self._user_of.get(client_id)

    def clients_of(self, user_id: int) -> set[int]:
        """The viser client ids of `user_id`'s open viewers."""
        with self._lock:
            return {client for client, user in self._user_of.items() if user == user_id}

    def pick(self, user_id: int, *, finding_id: int | None = None, rivet_id: int | None = None) -> None:
        """`user_id` clicked a finding's marker or a rivet in the 3D view."""
        with self._lock:
            count = self._picked.get(user_id, Pick()).count
            self._picked[user_id] = Pick(count + 1, finding_id, rivet_id)

    def picked(self, user_id: int) -> Pick:
        """How many things `user_id` clicked in this scene, and the last one."""
        with self._lock:
            return self._picked.get(user_id, Pick())
