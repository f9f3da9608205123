"""``/ws``: live events (drones, new rows, jobs) from the event hub, one JSON object each."""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from skyquery.server.auth import token_matches
from skyquery.server.context import ServerContext
from skyquery.server.jobs import FINAL

router = APIRouter(tags=["events"])

#: The close code for a wrong token.
CLOSE_BAD_TOKEN = 4401


async def _drain(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends until it goes away."""
    while True:
        await websocket.receive_text()


@router.websocket("/ws")
async def events(websocket: WebSocket, token: str | None = None) -> None:
    """Send the current drones and unfinished jobs, then every event as it is published."""
    ctx: ServerContext = websocket.app.state.server
    if token is not None and not token_matches(token, ctx.token):
        await websocket.close(code=CLOSE_BAD_TOKEN)
        return
    await websocket.accept()
    sub = ctx.hub.subscribe()
    reader = asyncio.create_task(_drain(websocket))
    try:
        for d in ctx.hub.drones():
            await websocket.send_json({"type": "drone", "drone": d.to_json()})
        for j in reversed(ctx.jobs.list()):
            if j.state not in FINAL:
                await websocket.send_json({"type": "job", "job": j.to_json()})
        while True:
            nxt = asyncio.ensure_future(sub.get())
            done, _ = await asyncio.wait({nxt, reader}, return_when=asyncio.FIRST_COMPLETED)
            if reader in done:
                nxt.cancel()
                break
            await websocket.send_json(nxt.result())
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        sub.close()
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
            await reader
