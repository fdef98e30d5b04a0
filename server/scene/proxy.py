"""Relaying a browser's WebSocket to a flight's viser server, so the scene is served from the app's origin."""

from __future__ import annotations

import asyncio

from fastapi import WebSocket, WebSocketDisconnect
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed
from websockets.typing import Subprotocol

from iiw.server.edge import MessageRate

TOO_MANY_MESSAGES = 4429  # WebSocket close code: the HTTP 429 of the 4000-4999 application range


async def relay(
    websocket: WebSocket, *, upstream_url: str, upstream_headers: dict[str, str], max_messages_per_s: float
) -> None:
    """Accept `websocket` with the viser subprotocol the browser asked for and pump frames both ways until either
    side closes. `upstream_headers` go to the viser server only (the ticket that admits this connection); a browser
    that sends more than `max_messages_per_s` is disconnected with TOO_MANY_MESSAGES."""
    # The viser client names its version as the subprotocol; the server rejects a mismatch, so pass it through.
    offered = [Subprotocol(p) for p in websocket.scope.get("subprotocols", [])]
    rate = MessageRate(max_messages_per_s)
    async with connect(
        upstream_url,
        subprotocols=offered or None,
        additional_headers=upstream_headers,
        max_size=None,
        compression=None,
        open_timeout=10,
    ) as upstream:
        await websocket.accept(subprotocol=upstream.subprotocol)

        async def browser_to_viser() -> None:
            try:
                while True:
                    message = await websocket.receive()
                    if message["type"] == "websocket.disconnect":
                        return
                    if not rate.allow():
                        await websocket.close(code=TOO_MANY_MESSAGES, reason="too many messages a second")
                        return
                    payload = message.get("bytes")
                    await upstream.send(payload if payload is not None else message["text"])
            except WebSocketDisconnect:
                return

        async def viser_to_browser() -> None:
            try:
                async for payload in upstream:
                    if isinstance(payload, bytes):
                        await websocket.send_bytes(payload)
                    else:
                        await websocket.send_text(payload)
            except ConnectionClosed:
                pass
            await websocket.close(code=upstream.close_code or 1000, reason=upstream.close_reason or "")

        pumps = [asyncio.create_task(browser_to_viser()), asyncio.create_task(viser_to_browser())]
        _, pending = await asyncio.wait(pumps, return_when=asyncio.FIRST_COMPLETED)
        for task in pending:
            task.cancel()
        await asyncio.gather(*pending, return_exceptions=True)
